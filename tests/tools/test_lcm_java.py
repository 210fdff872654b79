"""`make lcm-spy`'s Java types (tools/lcm-spy/build-java-types.sh): lcm-gen --java against the
lcm wheel's own lcm.jar; every LCM example of protocol/vectors decodes in Java and re-encodes to
the same bytes, so lcm-spy shows exactly what the Python and C++ types put on the wire."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHECK_JAVA = """
import java.io.*;
import java.nio.file.*;
import lcm.lcm.LCMEncodable;

public class Check {
  public static void main(String[] args) throws Exception {
    for (String line : Files.readAllLines(Paths.get(args[0]))) {
      String[] p = line.split(" ");
      byte[] data = new byte[p[1].length() / 2];
      for (int i = 0; i < data.length; i++) data[i] = (byte) Integer.parseInt(p[1].substring(2 * i, 2 * i + 2), 16);
      LCMEncodable m = (LCMEncodable) Class.forName(p[0]).getConstructor(byte[].class).newInstance((Object) data);
      ByteArrayOutputStream out = new ByteArrayOutputStream();
      m.encode(new DataOutputStream(out));
      System.out.println(p[0] + (java.util.Arrays.equals(out.toByteArray(), data) ? " same" : " DIFFERENT"));
    }
  }
}
"""


@pytest.mark.skipif(shutil.which("javac") is None, reason="no JDK (apt-get install default-jdk): make lcm-spy needs one")
def test_java_types_decode_every_lcm_example(tmp_path):
    r = subprocess.run([str(REPO / "tools/lcm-spy/build-java-types.sh"), sys.executable, str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    jar = tmp_path / "allegro_lcm.jar"
    examples = json.loads((REPO / "protocol/vectors/lcm_examples.json").read_text())["types"]
    (tmp_path / "examples.txt").write_text("".join(f"{e['type']} {e['encoded']}\n" for e in examples))
    (tmp_path / "Check.java").write_text(CHECK_JAVA)
    lcm_jar = Path(sysconfig.get_paths()["purelib"]) / "share" / "java" / "lcm.jar"
    cp = f"{lcm_jar}:{jar}:{tmp_path}"
    subprocess.run(["javac", "-cp", cp, "-d", str(tmp_path), str(tmp_path / "Check.java")], check=True)
    out = subprocess.run(["java", "-cp", cp, "Check", str(tmp_path / "examples.txt")],
                         capture_output=True, text=True, check=True).stdout.split("\n")
    assert [x for x in out if x] == [f"{e['type']} same" for e in examples]
    assert len(examples) == len(list((REPO / "protocol/lcm").glob("*.lcm")))


def test_without_a_jdk_it_says_what_to_install(tmp_path):
    env = {"PATH": str(tmp_path)}   # nothing found on PATH
    r = subprocess.run(["/bin/bash", str(REPO / "tools/lcm-spy/build-java-types.sh"), sys.executable, str(tmp_path)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "default-jdk" in r.stderr
