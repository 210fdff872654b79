"""tools/setup/install-debian-packages.sh: what counts as present, and the version listing CI logs."""
import os
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[3] / "tools" / "setup" / "install-debian-packages.sh"


def _run(tmp_path, text, *args):
    lst = tmp_path / "packages.txt"
    lst.write_text(text)
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True,
                          env=os.environ | {"ALLEGRO_DEBIAN_PACKAGES": str(lst)})


def test_installed_packages_and_present_commands_need_nothing(tmp_path):
    # bash is an installed package; the second is no package at all, but its command exists
    r = _run(tmp_path, "# comment\nbash\n\nno-such-package-xyz command=sh   # sh from anywhere\n")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""


def test_versions_lists_every_package_without_installing(tmp_path):
    r = _run(tmp_path, "bash\nno-such-package-xyz command=sh\nno-such-package-abc\n", "--versions")
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    assert lines[0].startswith("Debian packages (")
    assert lines[1].split()[0] == "bash" and lines[1].split()[1][0].isdigit()
    assert lines[2].split()[0] == "no-such-package-xyz" and "(not the package; sh" in lines[2]
    assert lines[3].split() == ["no-such-package-abc", "not", "installed"]
