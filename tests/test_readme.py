import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_command(heading: str) -> str:
    """The first shell line of the fenced block under a README heading."""
    text = (ROOT / "README.md").read_text()
    match = re.search(rf"{re.escape(heading)}.*?```(?:bash|sh)?\n(.+?)\n", text, flags=re.S)
    assert match, f"README has no command under {heading!r}"
    return match.group(1).strip()


def test_ci_runs_the_readme_test_command():
    command = readme_command("## Run the tests")
    assert "pytest" in command
    assert command in (ROOT / ".ci" / "run").read_text()


def test_readme_main_job_installs_the_cpu_torch_first():
    assert readme_command("## Run the main job").startswith("pip install torch==2.13.0")
