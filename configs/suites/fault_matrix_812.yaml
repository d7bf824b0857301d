# Issue 23's registered judgement of the collision monitor as a suite (the published fault-matrix table), on the
# monitor with memory_frames "degraded" (session 23; fault_matrix_810.yaml was the judgement of the code before):
#   lidarnav bench suite configs/suites/fault_matrix_812.yaml --out out/judge/on812 --workers 2 --json
# Every registered controller x every registered fault, 100 episodes per cell on fresh seed 812 (corridor, office,
# hall; realism on; the classic navigator on its sensed map with scan-matching pose, the learned models mapless),
# the collision monitor on. The folder is `lidarnav eval faults`'s own: the suite resumes the judgement that
# `bash benchmarks/faults_judgement.sh on` runs there, and adds results.parquet, summary.json and report.html.
name: fault_matrix_812
evaluation: faults
controllers: all
faults: all
episodes_per_cell: 100
seed: 812
kinds: [corridor, office, hall]
safety: true
