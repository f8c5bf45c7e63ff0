"""The README's examples and the package docstring run and say what they claim."""

import doctest
import re
from pathlib import Path

import symmo

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == ["al-gn", "al-exact", "ipopt-exact"]
    assert all(line.split()[1] == "True" for line in lines)
    objectives = [float(line.split()[3]) for line in lines]
    assert max(objectives) - min(objectives) <= 1e-3 * max(objectives)


def test_package_docstring_example():
    failures, tried = doctest.testmod(symmo, verbose=False)
    assert tried >= 5 and failures == 0


def test_quick_start_has_two_commands():
    text = README.read_text()
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", quick, flags=re.S)[0].strip().splitlines()
    assert len(commands) == 2
    assert "symmo compare" in commands[0] and "pytest" in commands[1]
