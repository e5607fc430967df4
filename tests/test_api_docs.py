"""Every python example of docs/api.md runs: the blocks in order in one namespace (as a reader
would paste them), in a scratch folder. A block right after ``<!-- not run: REASON -->`` is only
compiled (it trains for long); the reason must be given."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"
FENCE = re.compile(r"(?:<!--\s*not run:(?P<why>[^>]*)-->\s*\n)?```python\n(?P<code>.*?)```", re.S)


def _blocks() -> list[tuple[int, str, str | None]]:
    text = DOC.read_text()
    out = []
    for m in FENCE.finditer(text):
        why = m.group("why")
        out.append((text.count("\n", 0, m.start("code")) + 1, m.group("code"), None if why is None else why.strip()))
    return out


BLOCKS = _blocks()


def test_the_page_has_an_example_of_every_export():
    import socialdrive
    from socialdrive import api

    code = "\n".join(c for _, c, _ in BLOCKS)
    missing = [n for n in api.__all__ if n[0].islower() and f"sd.{n}(" not in code]
    assert not missing, missing
    assert set(api.__all__) <= set(socialdrive.__all__)
    assert sum(why is not None for _, _, why in BLOCKS) == 2 and all(why for _, _, why in BLOCKS if why is not None)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The namespace the page's blocks share, and their scratch folder (runs/... go there)."""
    return {"__name__": "docs_api"}, tmp_path_factory.mktemp("docs_api")


@pytest.mark.parametrize("line,code,why", BLOCKS, ids=[f"line{line}" for line, _, _ in BLOCKS])
def test_example_runs(line, code, why, page, monkeypatch):
    compiled = compile(code, f"{DOC}:{line}", "exec")
    if why is not None:
        return  # compiled only: see the reason on the page
    namespace, scratch = page
    monkeypatch.chdir(scratch)
    exec(compiled, namespace)
