"""The Python example reproduces the Rust run, and the type stub lists what the module has."""

import ast
import importlib.util
import pathlib
import subprocess
import sys

import numpy as np

import windup
import windup._windup as ext

ROOT = pathlib.Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "examples" / "python" / "paper_example.py"


def load_example():
    spec = importlib.util.spec_from_file_location("paper_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_python_closed_loop_gives_the_rust_scenarios_errors():
    ex = load_example()
    run = windup.run_scenario(ex.SCENARIO)
    path = ex.ideal_path(run)
    for case, compensate in [("compensated", True), ("uncompensated", False)]:
        errors = ex.gripper_error(path, ex.closed_loop(path, compensate=compensate))
        np.testing.assert_allclose(errors, run["columns"][f"{case}_position_error"], atol=1e-9)


def test_the_example_writes_its_figure(tmp_path):
    done = subprocess.run([sys.executable, str(EXAMPLE), "--out", str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "compensated 0.7592 in" in done.stdout
    assert (tmp_path / "paper_example.png").stat().st_size > 10_000


def test_the_stub_names_exactly_the_modules_public_names():
    stub = ast.parse((pathlib.Path(windup.__file__).parent / "_windup.pyi").read_text())
    names = set()
    for node in stub.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    aliases = {"ArrayLike", "FloatArray", "Method", "Status"}
    # The public names, and the one dunder the package promises.
    public = {n for n in dir(ext) if not n.startswith("_")} | {"__version__"}
    assert names - aliases - {"Any"} == public
    assert set(windup.__all__) == public


def test_the_readme_python_block_runs_and_prints():
    readme = (ROOT / "README.md").read_text()
    start = readme.index("```python\n") + len("```python\n")
    code = readme[start : readme.index("```", start)]
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith(windup.__version__)
    assert any(line.startswith("True (") for line in lines), "solve_ik's line"
    assert len(lines) >= 12
