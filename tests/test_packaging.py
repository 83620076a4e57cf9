"""One place for the pins: requirements files under envs/, mirrored by the conda env."""

import re

import yaml

from tests.conftest import REPO


def _pins(path):
    lines = [l.split("#")[0].strip() for l in (REPO / path).read_text().splitlines()]
    return [l for l in lines if l]


def test_every_runtime_dependency_is_pinned_exactly_and_torch_is_the_cpu_wheel():
    pins = _pins("envs/requirements.txt") + _pins("envs/requirements-dev.txt") + _pins("envs/requirements-slurm.txt")
    assert pins and all(re.fullmatch(r"[A-Za-z0-9_.\-]+==[0-9][A-Za-z0-9.+]*", p) for p in pins), pins
    assert "torch==2.13.0" in pins


def test_conda_env_mirrors_the_requirements():
    env = yaml.safe_load((REPO / "envs" / "xdmap.yaml").read_text())
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    assert sorted(p for p in pip if "==" in p) == sorted(_pins("envs/requirements.txt"))


def test_pyproject_reads_the_pins_from_envs():
    text = (REPO / "pyproject.toml").read_text()
    assert 'dependencies = { file = ["envs/requirements.txt"] }' in text
    assert not re.search(r"^dependencies\s*=\s*\[", text, re.M)


def test_readme_opens_with_the_two_commands_and_docs_hold_the_current_config_reference():
    from xdmap.config import reference_markdown

    text = (REPO / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("```")[1]
    assert [l.split("#")[0].strip() for l in quick.strip().splitlines()[1:]] == ["make run", "make test"]
    assert reference_markdown() in (REPO / "docs" / "config.md").read_text(), (
        "docs/config.md is stale: regenerate its table with python -m xdmap.config")
    for linked in ("docs/config.md", "docs/architecture.md", "benchmarks/README.md"):
        assert f"]({linked})" in text and (REPO / linked).is_file(), linked


def test_readme_counts_the_reliability_battery(request):
    """The README's count equals the collected battery cases. A session that collected the whole
    suite counts its own items (conftest marks them); one that ran a part collects again in a
    subprocess (14 CPU-s: every test module imported)."""
    import subprocess
    import sys

    config = request.config
    whole = (not config.getoption("keyword") and not config.getoption("markexpr")
             and all((config.invocation_params.dir / a).resolve() == REPO / "tests" for a in config.args))
    if whole:
        collected = sum(1 for item in request.session.items if item.get_closest_marker("battery"))
    else:
        result = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "battery",
                                 "-p", "no:cacheprovider"], cwd=REPO, capture_output=True, text=True, timeout=300)
        collected = int(re.search(r"(\d+)/\d+ tests collected", result.stdout).group(1))
    stated = int(re.search(r"The reliability battery is (\d+) test cases", (REPO / "README.md").read_text()).group(1))
    assert collected == stated and collected >= 60
