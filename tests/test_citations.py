"""A self-contained repository: every `docs/model.md §N[.M]` cited resolves to a heading of docs/model.md,
and no file names a document that is not in the repository."""
import re

import pytest

from conftest import CONFIGS

ROOT = CONFIGS.parent
FORBIDDEN = ("crossbridge.md", "pendulum.md", "huxley-numerics.md", "shared/", "huxley_dm.md", "huxley_fv.md")
CITATION = re.compile(r"docs/model\.md §(\d+(?:\.\d+)*)((?:\s*(?:,|-|–|and)\s*§\d+(?:\.\d+)*)*)")


def files():
    """Code, configs, docs, tests, benchmarks, notebooks and the README."""
    out = [ROOT / "README.md"]
    for folder in ("jumpopt", "docs", "configs", "tests", "benchmarks", "notebooks"):
        out += [p for p in (ROOT / folder).rglob("*") if p.suffix in (".py", ".md", ".toml", ".ipynb")
                and "__pycache__" not in p.parts]
    return out


def headings() -> set[str]:
    """Section numbers of docs/model.md: '## 7. ...' -> '7', '### 11.2 ...' -> '11.2'."""
    text = (ROOT / "docs" / "model.md").read_text()
    return {m.group(1) for m in re.finditer(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", text, re.M)}


def test_every_model_md_citation_resolves_to_a_heading():
    """Each cited section (lists and ranges included) is a heading; 'model.md' always as docs/model.md."""
    known = headings()
    assert {"1", "9", "11", "11.4", "12"} <= known
    bad, bare, n = [], [], 0
    for path in files():
        text = path.read_text()
        for m in CITATION.finditer(text):
            for number in [m.group(1)] + re.findall(r"§(\d+(?:\.\d+)*)", m.group(2)):
                n += 1
                if number not in known:
                    bad.append(f"{path.relative_to(ROOT)}: §{number}")
        if path.name not in ("model.md", "test_citations.py"):
            bare += [f"{path.relative_to(ROOT)}" for _ in re.finditer(r"(?<!docs/)\bmodel\.md", text)]
    assert n > 50 and not bad, bad
    assert not bare, bare


@pytest.mark.parametrize("name", FORBIDDEN)
def test_no_file_names_a_document_outside_the_repository(name):
    """Code, docs, configs, tests and the README never name the project's private reference documents."""
    hits = [str(p.relative_to(ROOT)) for p in files() if name in p.read_text()
            and p.name != "test_citations.py"]
    assert not hits, hits
