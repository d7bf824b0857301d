"""No code execution from files and no network listeners (issue 23): a grep over ``lidarnav/`` for forbidden calls.

Forbidden in every module: ``pickle.load(s)`` / ``pickle.Unpickler`` / ``marshal.load(s)`` / ``shelve``,
``allow_pickle=True``, ``torch.load(...)`` without ``weights_only=True``, ``yaml.load(`` (only ``yaml.safe_load``),
``yaml.unsafe_load`` / ``yaml.full_load`` / ``yaml.Loader`` / ``yaml.UnsafeLoader``, bare ``eval(`` / ``exec(``
(``model.eval()`` is a method and fine), ``jsonpickle``. Forbidden outside :data:`LISTENER_MODULES`: socket listeners
(``socket.socket(``, ``.bind(``, ``.listen(``, ``http.server``, ``socketserver``, ``asyncio.start_server``,
``websockets.serve``). A module that serves (the Foxglove live view) must bind 127.0.0.1 only, only when asked, and be
named in the allow-list.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "lidarnav"

# modules (paths relative to lidarnav/) allowed to open a listening socket: each serves only on 127.0.0.1 and only
# when the user asks for it (test_listeners_bind_loopback_only checks the first half)
LISTENER_MODULES: frozenset[str] = frozenset({"io/foxglove_live.py"})  # lidarnav record --foxglove PORT

_ALWAYS = [
    (re.compile(r"\bpickle\s*\.\s*(load|loads|Unpickler)\b"), "pickle load from data"),
    (re.compile(r"\b(c?pickle|dill|cloudpickle)\s*\.\s*(load|loads)\s*\("), "pickle load from data"),
    (re.compile(r"\bmarshal\s*\.\s*loads?\s*\("), "marshal load"),
    (re.compile(r"^\s*(import|from)\s+(shelve|jsonpickle)\b", re.M), "shelve / jsonpickle"),
    (re.compile(r"allow_pickle\s*=\s*True"), "numpy allow_pickle=True"),
    (re.compile(r"\byaml\s*\.\s*(load|load_all|unsafe_load|unsafe_load_all|full_load|full_load_all)\s*\("),
     "yaml.load family (use yaml.safe_load)"),
    (re.compile(r"\byaml\s*\.\s*(Unsafe|Full)?Loader\b"), "an unsafe yaml Loader"),
    (re.compile(r"(?<![.\w])(eval|exec)\s*\("), "eval / exec"),
    (re.compile(r"\bnp\s*\.\s*load\s*\([^)]*allow_pickle\s*=\s*True"), "numpy allow_pickle=True"),
]
_LISTENERS = [
    (re.compile(r"\bsocket\s*\.\s*socket\s*\("), "socket.socket("),
    (re.compile(r"\.\s*bind\s*\(\s*\("), ".bind(("),
    (re.compile(r"\.\s*listen\s*\(\s*\d*\s*\)"), ".listen("),
    (re.compile(r"\bhttp\s*\.\s*server\b"), "http.server"),
    (re.compile(r"\bsocketserver\b"), "socketserver"),
    (re.compile(r"\bstart_server\s*\("), "asyncio start_server"),
    (re.compile(r"\bwebsockets\s*\.\s*serve\b"), "websockets.serve"),
]
_TORCH_LOAD = re.compile(r"\btorch\s*\.\s*load\s*\(")


def _strip_comments(text: str) -> str:
    """``text`` with comments and string literals (docstrings included) blanked out, lines and columns kept:
    the forbidden calls are looked for in code, not in prose that mentions them."""
    import io
    import tokenize

    starts = [0] + [m.end() for m in re.finditer("\n", text)]  # tokenize counts rows by "\n" only
    spans = []
    try:
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type in (tokenize.COMMENT, tokenize.STRING):
                spans.append((starts[tok.start[0] - 1] + tok.start[1], starts[tok.end[0] - 1] + tok.end[1]))
    except (tokenize.TokenError, IndentationError, SyntaxError):
        return text
    parts, pos = [], 0
    for a, b in spans:
        parts.append(text[pos:a])
        parts.append(re.sub(r"[^\n]", " ", text[a:b]))
        pos = b
    parts.append(text[pos:])
    return "".join(parts)


def _call_args(code: str, start: int) -> str:
    """The text from the ``(`` at ``start`` to its matching ``)``."""
    depth = 0
    for i in range(start, len(code)):
        if code[i] == "(":
            depth += 1
        elif code[i] == ")":
            depth -= 1
            if depth == 0:
                return code[start : i + 1]
    return code[start:]


def find_forbidden(text: str, module: str = "<string>") -> list[str]:
    """Every forbidden call in the Python source ``text`` as ``"module:line: what"``."""
    patterns = [rx for rx, _ in _ALWAYS + _LISTENERS] + [_TORCH_LOAD]
    if not any(rx.search(text) for rx in patterns):  # blanking only removes matches: nothing to look at
        return []
    code = _strip_comments(text)
    found = []

    def line_of(pos: int) -> int:
        return code.count("\n", 0, pos) + 1

    for rx, what in _ALWAYS:
        for m in rx.finditer(code):
            found.append(f"{module}:{line_of(m.start())}: {what}")
    for m in _TORCH_LOAD.finditer(code):
        args = _call_args(code, m.end() - 1)
        if not re.search(r"weights_only\s*=\s*True", args):
            found.append(f"{module}:{line_of(m.start())}: torch.load without weights_only=True")
    if module not in LISTENER_MODULES:
        for rx, what in _LISTENERS:
            for m in rx.finditer(code):
                found.append(f"{module}:{line_of(m.start())}: network listener ({what})")
    return sorted(set(found))


def scan_package(root: Path = ROOT) -> list[str]:
    found = []
    for p in sorted(root.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        found += find_forbidden(p.read_text(encoding="utf-8"), p.relative_to(root).as_posix())
    return found


def test_no_forbidden_calls_in_lidarnav():
    assert ROOT.is_dir()
    assert scan_package() == []


@pytest.mark.parametrize(
    "src",
    [
        "import pickle\nx = pickle.load(open(p, 'rb'))\n",
        "import pickle\nx = pickle.loads(b)\n",
        "import numpy as np\na = np.load(p, allow_pickle=True)\n",
        "import torch\nm = torch.load(p)\n",
        "import torch\nm = torch.load(p, map_location='cpu', weights_only=False)\n",
        "import torch\nm = torch.load(\n    p,\n    map_location='cpu',\n)\n",
        "import yaml\nd = yaml.load(text)\n",
        "import yaml\nd = yaml.load(text, Loader=yaml.Loader)\n",
        "import yaml\nd = yaml.unsafe_load(text)\n",
        "import yaml\nd = yaml.full_load(text)\n",
        "v = eval(line)\n",
        "exec(code, {})\n",
        "import socket\ns = socket.socket(socket.AF_INET, socket.SOCK_STREAM)\n",
        "s.bind(('0.0.0.0', 8765))\ns.listen(5)\n",
        "from http.server import HTTPServer\n",
        "import socketserver\n",
        "import marshal\nc = marshal.loads(b)\n",
    ],
)
def test_checker_finds_a_forbidden_call(src):
    assert find_forbidden(src, "m.py"), src


@pytest.mark.parametrize(
    "src",
    [
        "import yaml\nd = yaml.safe_load(text)\ns = yaml.safe_dump(d)\n",
        "import torch\nm = torch.load(p, map_location='cpu', weights_only=True)\n",
        "import numpy as np\na = np.load(p, allow_pickle=False)\n",
        "model.eval()\nnet = model.eval()\n",
        "# torch.load(p) in a comment, pickle.load too\nx = 1\n",
        '"""Docs may say yaml.load( and eval( and socket.socket(."""\n',
        "def evaluate(x):\n    return x\ny = evaluate(1)\n",
    ],
)
def test_checker_passes_safe_code(src):
    assert find_forbidden(src, "m.py") == []


def test_checker_runs_on_a_file_with_a_forbidden_call(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "ok.py").write_text("import yaml\nd = yaml.safe_load('a: 1')\n")
    (pkg / "sub" / "bad.py").write_text("import yaml\n\n\nd = yaml.load('a: 1')\n")
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "bad.py").write_text("eval('1')\n")
    assert scan_package(pkg) == ["sub/bad.py:4: yaml.load family (use yaml.safe_load)"]


def test_listener_allow_list():
    src = "import socket\ns = socket.socket()\ns.bind(('127.0.0.1', 8765))\n"
    assert find_forbidden(src, "viz/other.py")
    assert find_forbidden(src, next(iter(LISTENER_MODULES))) == []


_ANY_HOST = re.compile(r"""["'](0\.0\.0\.0|::)["']|\bINADDR_ANY\b|host\s*=\s*(None|""|'')""")


@pytest.mark.parametrize("module", sorted(LISTENER_MODULES))
def test_listeners_bind_loopback_only(module):
    p = ROOT / module
    if not p.is_file():
        pytest.skip(f"{module} is not in this tree")
    text = p.read_text(encoding="utf-8")
    assert "127.0.0.1" in text, f"{module}: a listener must name the loopback address"
    code = _strip_comments(text)
    # host arguments come from a constant: no other literal address, no all-interfaces binding
    assert not _ANY_HOST.search(text), f"{module}: binds all interfaces?"
    assert re.search(r"host\s*=\s*HOST\b", code) or "127.0.0.1" in code
