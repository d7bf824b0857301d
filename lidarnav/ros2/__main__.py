from lidarnav.ros2 import main

main()
