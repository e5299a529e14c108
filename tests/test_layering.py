"""The library never imports viser: only explorer/ does (and `cigan explore` reaches it lazily)."""

import subprocess
import sys
from pathlib import Path

LIBRARY = ["cigan", "cigan.cli", "cigan.domains", "cigan.data", "cigan.baselines", "cigan.evaluation",
           "cigan.planning", "cigan.model.train", "cigan.model.checkpoint", "cigan.causal_infogan"]


def test_importing_the_library_does_not_import_viser():
    code = "import sys\n" + "".join(f"import {m}\n" for m in LIBRARY) + "assert 'viser' not in sys.modules, 'viser'\n"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_no_library_file_imports_viser():
    root = Path(__file__).resolve().parents[1] / "cigan"
    offenders = [str(p) for p in root.rglob("*.py") if "import viser" in p.read_text() or "from viser" in p.read_text()]
    assert offenders == []
