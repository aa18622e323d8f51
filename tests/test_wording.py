"""The product speaks of itself: no lab-notebook wording in the shipped text.

README.md, docs/, solcasadi/, examples/ and tests/ must not speak of the way the
work was organised (work periods, assistants, tracker numbers, throwaway code, a
design file that is not in the repository). Tuning history lives in dated records
under lab/records/, outside the package and the docs build.

The forbidden words are assembled from pieces so that this file does not match
its own check.
"""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCANNED = ("README.md", "docs", "solcasadi", "examples", "tests")
SKIP_DIRS = {"_build", "__pycache__", ".pytest_cache", ".hypothesis"}

_WORDS = ["ses" + "sion", "hel" + "per", "iss" + r"ue [0-9]", "proto" + "type", "DES" + r"IGN\.md"]
PATTERN = re.compile("|".join(_WORDS), re.IGNORECASE)


def _text_files():
    for entry in SCANNED:
        path = os.path.join(ROOT, entry)
        if os.path.isfile(path):
            yield path
            continue
        for dirpath, dirnames, filenames in os.walk(path):
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS)
            for name in sorted(filenames):
                yield os.path.join(dirpath, name)


def _read_text(path):
    with open(path, "rb") as fh:
        data = fh.read()
    if b"\0" in data:
        return None                       # binary (figures, objects)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _hits(text):
    return [(i, line.strip()) for i, line in enumerate(text.splitlines(), 1) if PATTERN.search(line)]


def test_pattern_catches_what_it_should():
    for bad in ["in the third " + "Ses" + "sion", "hel" + "per B", "see iss" + "ue 3", "a proto" + "type",
                "contract in DES" + "IGN.md"]:
        assert PATTERN.search(bad), bad
    assert not PATTERN.search("issue a warning; a design choice; the helpful default")


def test_no_lab_notebook_wording():
    found = []
    scanned = 0
    for path in _text_files():
        text = _read_text(path)
        if text is None:
            continue
        scanned += 1
        rel = os.path.relpath(path, ROOT)
        found += [f"{rel}:{i}: {line[:160]}" for i, line in _hits(text)]
        if PATTERN.search(os.path.basename(path)):
            found.append(f"{rel}: file name")
    assert scanned > 50, f"only {scanned} text files scanned; is the tree complete?"
    assert not found, "lab-notebook wording in project files:\n" + "\n".join(found)
