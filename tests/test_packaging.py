"""Packaging: environment.yml agrees with pyproject.toml; the import stays light and fast."""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# pip name -> conda name where they differ
CONDA_NAMES = {"torch": "pytorch", "soundfile": "pysoundfile"}


def _req_name_spec(req: str) -> tuple[str, str]:
    m = re.match(r"^\s*([A-Za-z0-9_.\-]+)\s*(.*)$", req)
    assert m, req
    return m.group(1).lower(), m.group(2).replace(" ", "")


def _env_entries() -> tuple[dict[str, str], dict[str, str]]:
    conda, pip = {}, {}
    in_pip = False
    for line in (ROOT / "environment.yml").read_text().splitlines():
        s = line.split("#")[0].rstrip()
        if not s.strip():
            continue
        if s.strip() == "- pip:":
            in_pip = True
            continue
        m = re.match(r"^(\s*)- (.+)$", s)
        if not m:
            in_pip = False if not s.startswith(" ") else in_pip
            continue
        indent, item = len(m.group(1)), m.group(2).strip()
        if indent <= 2:
            in_pip = False
        target = pip if in_pip else conda
        if item.startswith("-e") or item == "pip":
            continue
        name, spec = _req_name_spec(item.replace("=", "==", 1) if re.match(r"^[\w\-]+=[^=<>]", item) else item)
        target[name] = spec
    return conda, pip


def test_environment_yml_matches_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"]) + list(project["optional-dependencies"]["dev"])
    conda, pip = _env_entries()
    missing, mismatched = [], []
    for req in reqs:
        name, spec = _req_name_spec(req)
        cname = CONDA_NAMES.get(name, name)
        if cname in conda:
            got = conda[cname]
        elif name in pip:
            got = pip[name]
        else:
            missing.append(name)
            continue
        if got != spec:
            mismatched.append(f"{name}: pyproject {spec!r} vs environment.yml {got!r}")
    assert not missing, f"in pyproject.toml but not environment.yml: {missing}"
    assert not mismatched, "version bounds differ: " + "; ".join(mismatched)
    assert conda.get("python", "").startswith("==3."), "environment.yml should pin a python"


def test_torch_not_pinned_exactly():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    torch_req = [r for r in project["dependencies"] if r.startswith("torch")]
    assert torch_req and "==" not in torch_req[0], "a library must not pin torch exactly"


def test_import_is_light_and_fast():
    code = ("import sys, time; t=time.perf_counter(); import rdkit_dance; dt=time.perf_counter()-t;"
            "heavy=[m for m in ('torch','librosa','pyvista','vtk','matplotlib','networkx','numba')"
            " if m in sys.modules]; print(repr(heavy), dt)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    heavy, dt = out.stdout.rsplit(" ", 1)
    assert heavy.strip() == "[]", f"import rdkit_dance pulled in {heavy}"
    assert float(dt) < 2.0, f"import took {dt} s"


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "rdkit_dance.cli", "--version"],
                         capture_output=True, text=True)
    assert out.returncode == 0 and "rdkit-dance" in out.stdout


def test_license_file_is_the_mit_licence_pyproject_names():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    text = (ROOT / "LICENSE").read_text()
    assert project["license"] == "MIT"
    assert text.startswith("MIT License")
    assert "Copyright (c) 2026 rdkit_dance developers" in text
    assert "WITHOUT WARRANTY OF ANY KIND" in text


def test_citation_cff_parses_and_cites_the_toolkit_and_the_paper():
    import yaml

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert cff["cff-version"].startswith("1.2")
    # The toolkit: the file's own entry agrees with the package metadata.
    assert cff["type"] == "software" and "rdkit_dance" in cff["title"]
    assert str(cff["version"]) == project["version"]
    assert cff["license"] == project["license"]
    # The paper, as the preferred citation and among the references.
    doi = "10.11959/j.issn.2096-0271.2023004"
    papers = [cff["preferred-citation"]] + [r for r in cff["references"]
                                            if str(r.get("doi")) == doi]
    assert len(papers) == 2
    for paper in papers:
        assert str(paper["doi"]) == doi and paper["type"] == "article"
        assert paper["title"].startswith("Rhythm dancer: 3D dance generation")
        assert [a["family-names"] for a in paper["authors"]] == ["He", "Peng", "Wang", "Xiao"]
        assert paper["journal"] == "Big Data Research" and paper["year"] == 2023


def test_every_subpackage_is_installed():
    # [tool.setuptools] packages is an explicit list: a subpackage missing there works in an
    # editable install and is absent from a wheel (ImportError for users, never in CI).
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "rdkit_dance").rglob("__init__.py")}
    assert found - listed == set(), f"not in pyproject's packages: {sorted(found - listed)}"
    assert listed - found == set(), f"listed but no such package: {sorted(listed - found)}"


def test_the_wheel_holds_every_file_of_the_package(tmp_path):
    # The studio's Voila template, the widgets' JS/CSS and the JSON tables are package data:
    # an editable install reads them from the checkout, a wheel only if pyproject lists them
    # (setuptools warns about the template folder; this says whether it is really shipped).
    import shutil
    import zipfile

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the git checkout (its tracked files are the reference)")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(tmp_path), str(ROOT)], capture_output=True, text=True)
    if r.returncode != 0 and "No module named" in r.stderr:
        pytest.skip(f"cannot build a wheel here: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("rdkit_dance-*.whl")
    shipped = set(zipfile.ZipFile(wheel).namelist())
    tracked = subprocess.run(["git", "ls-files", "rdkit_dance"], capture_output=True, text=True,
                             cwd=ROOT, check=True).stdout.split()
    assert tracked and set(tracked) - shipped == set()
    assert "rdkit_dance/studio/voila/templates/rdkit-studio/index.html.j2" in shipped
