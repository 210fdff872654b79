"""allegro-auth (tools/allegro_tools/deploy/auth_cli.py): keygen and check."""

import os

from allegro_protocol.auth import MIN_KEY_BYTES
from allegro_tools.deploy import auth_cli


def test_cli_keygen_and_check(tmp_path, capsys):
    assert auth_cli.main(["keygen", "--key-id", "4"]) == 0
    line = capsys.readouterr().out.strip()
    key_id, secret_hex = line.split()
    assert key_id == "4" and len(bytes.fromhex(secret_hex)) == MIN_KEY_BYTES
    path = tmp_path / "keys"
    path.write_text(line + "\n")
    os.chmod(path, 0o600)
    assert auth_cli.main(["check", str(path)]) == 0
    assert "1 key(s), ids 4" in capsys.readouterr().out
    path.write_text("4 00\n")
    assert auth_cli.main(["check", str(path)]) == 1
    assert "line 1" in capsys.readouterr().err
    assert auth_cli.main(["keygen", "--key-id", str(2**32)]) == 2
