"""Shared machinery of the reader fuzz targets (issue 23, "Bad input, fuzzed").

A target feeds generated files to one public reader and accepts exactly two outcomes:

* the reader returns, and the result passes the target's well-formedness check;
* the reader raises a :class:`lidarnav.errors.LidarnavError` whose message names the file (and, for the errors that
  carry one, a non-empty place: ``where`` / ``field`` / ``line``).

Anything else fails the test: any other exception type, an input that takes longer than :data:`TIME_LIMIT_S`, or one
that makes the process' peak resident memory jump by more than :data:`RSS_JUMP_MB`.

Inputs are valid seed files that the targets build themselves, mutated (:func:`mutated`): byte flips, truncation,
deletion, duplication, insertion of interesting tokens (huge counts, negative / NaN numbers, invalid UTF-8, YAML
syntax, ...), replacement of a number or word of the text by such a token; plus pure random bytes.

Example counts: :func:`fuzz_settings` gives each target its small CI count; ``LIDARNAV_FUZZ_EXAMPLES=10000`` raises
every target to that many. Each target counts what it saw (:data:`COUNTS`); with ``LIDARNAV_FUZZ_REPORT=file.json``
the session writes the counts there (``benchmarks/fuzz_readers.py`` uses it).
"""

from __future__ import annotations

import json
import os
import random
import re
import resource
import signal
import threading
import time
from collections import Counter, defaultdict
from contextlib import contextmanager
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from lidarnav.errors import CloudFileError, LidarnavError, LogFileError, WorldFileError

TIME_LIMIT_S = float(os.environ.get("LIDARNAV_FUZZ_TIME_LIMIT", "2.0"))
RSS_JUMP_MB = 512
LONG_EXAMPLES = int(os.environ.get("LIDARNAV_FUZZ_EXAMPLES", "0") or 0)

# target -> Counter of outcomes ("ok", or the LidarnavError subclass name)
COUNTS: dict[str, Counter] = defaultdict(Counter)


def fuzz_settings(ci_examples: int):
    """Hypothesis settings of a target: ``ci_examples`` inputs, or ``LIDARNAV_FUZZ_EXAMPLES`` when set."""
    return settings(
        max_examples=LONG_EXAMPLES or ci_examples,
        deadline=None,  # the per-input limit is ours (time_limit), not hypothesis' deadline
        suppress_health_check=list(HealthCheck),
        database=None,
    )


class InputTimeout(BaseException):
    """An input ran past the per-input time limit (a BaseException, so a reader's ``except Exception`` can't eat it)."""


def _on_alarm(signum, frame):
    raise InputTimeout


@contextmanager
def time_limit(seconds: float, what: str):
    """Fail when the block runs longer than ``seconds``: SIGALRM interrupts Python code; compiled loops that cannot
    be interrupted are caught by the elapsed time afterwards."""
    use_alarm = threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer")
    old = signal.signal(signal.SIGALRM, _on_alarm) if use_alarm else None
    if use_alarm:
        signal.setitimer(signal.ITIMER_REAL, seconds)
    t0 = time.perf_counter()
    try:
        yield
    except InputTimeout:
        raise AssertionError(f"{what}: hung (interrupted after {seconds} s)") from None
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    dt = time.perf_counter() - t0
    assert dt <= seconds, f"{what}: took {dt:.2f} s (limit {seconds} s per input)"


def _max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def check_error_names_place(e: LidarnavError, path: Path) -> None:
    """The error must name the file; the errors that carry a place must carry a non-empty one."""
    msg = str(e)
    assert str(path) in msg, f"{type(e).__name__} does not name the file {path}: {msg!r}"
    if isinstance(e, CloudFileError):
        assert e.where, f"CloudFileError without a place: {msg!r}"
    elif isinstance(e, WorldFileError):
        assert e.field, f"WorldFileError without a field: {msg!r}"
    elif isinstance(e, LogFileError):
        assert isinstance(e.line, int) and e.line >= 0, f"LogFileError with line {e.line!r}: {msg!r}"


def run_reader(target: str, reader, path: Path, data: bytes | None = None, check=None, name_path: Path | None = None):
    """Write ``data`` to ``path`` (when given), call ``reader(path)`` under the limits and judge the outcome.

    ``check(result)`` asserts that a returned result is well-formed; ``name_path`` is the file the error must name
    (default ``path``; a ROS map's image error names the image). Returns the result, or None after a project error.
    """
    if data is not None:
        path.write_bytes(data)
    rss0 = _max_rss_mb()
    try:
        with time_limit(TIME_LIMIT_S, f"{target} on {len(data) if data is not None else '?'} bytes"):
            out = reader(path)
    except LidarnavError as e:
        names = list(name_path) if isinstance(name_path, list | tuple) else [name_path or path]
        check_error_names_place(e, next((p for p in names if str(p) in str(e)), names[0]))
        COUNTS[target][type(e).__name__] += 1
        out = None
    except AssertionError:
        raise
    except BaseException as e:  # noqa: BLE001 - every other exception is a reader bug
        raise AssertionError(f"{target}: {type(e).__name__} escaped the reader: {e}") from e
    else:
        if check is not None:
            check(out)
        COUNTS[target]["ok"] += 1
    jump = _max_rss_mb() - rss0
    assert jump <= RSS_JUMP_MB, f"{target}: peak memory grew by {jump:.0f} MB on one input"
    return out


def write_report(path) -> None:
    rep = {t: {"inputs": sum(c.values()), "outcomes": dict(sorted(c.items()))} for t, c in sorted(COUNTS.items())}
    Path(path).write_text(json.dumps(rep, indent=1, sort_keys=True) + "\n")


# ---------------------------------------------------------------------------------------------------------------------
# input generation

INTERESTING = (
    b"0", b"1", b"-1", b"2", b"-0", b"3", b"7", b"255", b"256", b"65535", b"65536", b"2147483647", b"2147483648",
    b"4294967295", b"4294967296", b"1000000000000", b"-1000000000000", b"9223372036854775807", b"9223372036854775808",
    b"18446744073709551616", b"9" * 40, b"1e12", b"1e308", b"1e309", b"-1e309", b"1e-320", b"nan", b"NaN", b"-nan",
    b"inf", b"-inf", b"Infinity", b"0x10", b"1_0", b"0.5", b"-0.5", b"3.", b".", b"-", b"+", b"e", b"1e", b"",
    b" ", b"  ", b"\t", b"\n", b"\r", b"\r\n", b"\x00", b"\x7f", b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xe2\x82",
    b"#", b"%", b"'", b'"', b"\\", b"{", b"}", b"[", b"]", b"[]", b"{}", b"- ", b": ", b",", b"&a ", b"*a",
    b"!!binary ", b"!!python/object/apply:os.system ['true']", b"~", b"null", b"true", b"false", b"yes",
    b"<", b">", b"</a>", b"<a>", b"&amp;", b"&#0;", b"]]>", b"=", b"x" * 300,
)

_TOKEN_RE = re.compile(rb"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+)|[A-Za-z_][A-Za-z0-9_:./]*")


_OPS = ("replace",) * 30 + ("insert",) * 20 + ("flip",) * 15 + ("set",) * 5 + ("delete",) * 10 + ("duplicate",) * 8 + (
    "random",
) * 7 + ("truncate",) * 5


def mutate(seed: bytes, rng: random.Random, tokens: tuple[bytes, ...], max_ops: int = 4) -> bytes:
    """``seed`` after 1..max_ops mutations drawn uniformly by ``rng`` (a classic mutational fuzzer's choices:
    hypothesis' own draws lean to small numbers, which would mostly truncate at byte 0)."""
    data = bytearray(seed)
    for _ in range(rng.randint(1, max_ops)):
        op = rng.choice(_OPS)
        n = len(data)
        pos = rng.randint(0, n)
        if op == "flip" and n:
            data[min(pos, n - 1)] ^= 1 << rng.randint(0, 7)
        elif op == "set" and n:
            data[min(pos, n - 1)] = rng.randint(0, 255)
        elif op == "truncate":
            del data[pos:]
        elif op == "delete":
            del data[pos : pos + rng.randint(1, 64)]
        elif op == "insert":
            data[pos:pos] = rng.choice(tokens)
        elif op == "replace":
            spans = [m.span() for m in _TOKEN_RE.finditer(bytes(data))]
            if spans:
                a, b = rng.choice(spans)
                data[a:b] = rng.choice(tokens)
        elif op == "duplicate":
            data[pos:pos] = data[pos : pos + rng.randint(1, 256)]
        elif op == "random":
            data[pos:pos] = rng.randbytes(rng.randint(1, 32))
    return bytes(data)


@st.composite
def mutated(draw, seeds: list[bytes], extra_tokens: tuple[bytes, ...] = (), max_ops: int = 4) -> bytes:
    """A seed after 1..max_ops random mutations."""
    seed = draw(st.sampled_from(seeds))
    rng = random.Random(draw(st.integers(0, 2**64 - 1)))
    return mutate(seed, rng, INTERESTING + tuple(extra_tokens), max_ops)


def inputs(seeds: list[bytes], extra_tokens: tuple[bytes, ...] = (), max_random: int = 512):
    """Mostly mutated seeds, some unmutated seeds, some pure random bytes (the empty file included)."""
    return st.one_of(
        mutated(seeds, extra_tokens),
        mutated(seeds, extra_tokens),
        mutated(seeds, extra_tokens),
        st.sampled_from(seeds),
        st.binary(max_size=max_random),
    )


# ---------------------------------------------------------------------------------------------------------------------
# structured documents (YAML / JSON): replace, delete or add a value somewhere in the tree

ODD_VALUES = (
    None, True, False, 0, 1, -1, 2, 10**12, -(10**12), 2**64, 2**70, 0.5, -0.5, 1e308, -1e308, float("nan"),
    float("inf"), float("-inf"), "", "x", "nan", "1", "0.5", "inf", "wall", "circle", "polygon", [], {}, [0], [1, 2],
    [1, 2, 3], [1, 2, 3, 4], [[0, 0], [1, 0], [1, 1]], [[0, 0], [0, 0], [0, 0]], {"a": 1}, {"stage": "x"},
    {1: 2}, {None: 1}, {"kind": "circle"}, ["x"], [None], "x" * 200,
)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def mutate_tree(doc, rng: random.Random, values=ODD_VALUES, max_ops: int = 3):
    """A deep copy of ``doc`` with 1..max_ops values replaced, keys deleted or keys added."""
    import copy

    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, max_ops)):
        paths = list(_paths(doc))
        path = rng.choice(paths)
        new = copy.deepcopy(rng.choice(values))
        if not path:
            doc = new if rng.random() < 0.2 else doc
            continue
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        op = rng.choice(("replace", "replace", "replace", "delete", "add"))
        if op == "replace":
            parent[path[-1]] = new
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[rng.choice(("extra", 7, None, "name", "kind", "stages", "image", "z"))] = new
        else:
            parent.insert(path[-1], new)
    return doc


def dump_doc(doc, fmt: str) -> bytes:
    import yaml

    if fmt == "json":
        return json.dumps(doc, default=str).encode()
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None).encode()


@st.composite
def documents(draw, seeds: list, fmt: str = "yaml", values=ODD_VALUES, tokens: tuple[bytes, ...] = ()) -> bytes:
    """A seed document mutated as a tree, then (sometimes) as text."""
    rng = random.Random(draw(st.integers(0, 2**64 - 1)))
    doc = mutate_tree(draw(st.sampled_from(seeds)), rng, values)
    try:
        text = dump_doc(doc, fmt)
    except (TypeError, ValueError):
        text = dump_doc(draw(st.sampled_from(seeds)), fmt)
    if rng.random() < 0.3:
        text = mutate(text, rng, INTERESTING + tuple(tokens), 2)
    return text


def doc_inputs(seeds: list, fmt: str = "yaml", values=ODD_VALUES, tokens: tuple[bytes, ...] = ()):
    """Tree-mutated documents, text-mutated documents and random bytes."""
    texts = [dump_doc(s, fmt) for s in seeds]
    return st.one_of(documents(seeds, fmt, values, tokens), documents(seeds, fmt, values, tokens),
                     inputs(texts, tokens, max_random=256))
