"""Every fenced Python block of docs/python.md runs, in order, in a fresh folder."""
import os
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "python.md"


def test_every_example_of_the_python_docs_runs(tmp_path, capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) >= 6
    namespace: dict = {}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        for block in blocks:
            exec(compile(block, str(DOC), "exec"), namespace)
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "('amplitude', 'frequency') (2, 1)" in out
    assert "solver.rtol = 2" in out and "(from --set)" in out
    assert "('amplitude', 'frequency', 'v0') (1, 1, 2)" in out
    assert "('amplitude_um', 'modulus_MPa')" in out
    assert "detached" in out and "True" in out.splitlines()[-1]


def test_the_readme_python_example_runs(tmp_path, capsys):
    import shutil
    root = DOC.parents[1]
    block, = re.findall(r"```python\n(.*?)```", (root / "README.md").read_text(), flags=re.S)
    shutil.copytree(root / "configs", tmp_path / "configs")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(block, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    assert (tmp_path / "rig.h5").exists()
    assert capsys.readouterr().out.strip().endswith("detached")
