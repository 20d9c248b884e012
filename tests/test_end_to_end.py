"""The user path: the README's quick-start command, run as a newcomer would, on a fresh copy."""

import json
import os
import subprocess

from test_readme import ROOT, quick_start_commands


def test_quick_start_command_gives_the_promised_files(tmp_path):
    """Copies the tracked files, runs the first quick-start command verbatim, checks its outputs."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    work = tmp_path / "repo"
    for name in files:
        src, dst = ROOT / name, work / name
        if src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(src.read_bytes())
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "VIRTUAL_ENV"))}
    command = quick_start_commands()[0]
    proc = subprocess.run(["bash", "-c", command], cwd=work, capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Table 6" in proc.stdout and "Table 7" in proc.stdout
    out = work / "results"
    result = json.loads((out / "result.json").read_text())
    assert result["success"] is True
    assert result["resimulated_endurance_time_s"] > 0
    for name in ("fatigue.png", "fatigue.svg", "posture.png", "posture.svg", "summary.png", "viewer.html"):
        assert (out / name).stat().st_size > 1000, name
    for joint in result["target_load"]:
        assert (out / f"fatigue_{joint}.png").is_file()
