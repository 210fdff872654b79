#!/usr/bin/env bash
# Build the project's LCM types for Java (lcm-gen --java) into OUT/allegro_lcm.jar, against the
# lcm.jar that the lcm wheel ships, so that lcm-spy (CLASSPATH=OUT/allegro_lcm.jar) decodes them.
# Needs a JDK (javac, jar: Debian's default-jdk). Usage: build-java-types.sh VENV_PYTHON OUT
set -euo pipefail
py=${1:?venv python}; out=${2:?output folder}
repo="$(cd "$(dirname "$0")/../.." && pwd)"
for tool in javac jar; do
  command -v "$tool" >/dev/null || { echo "lcm-spy: $tool not found: install a JDK (apt-get install default-jdk)" >&2; exit 2; }
done
purelib="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
lcm_jar="$purelib/share/java/lcm.jar"
[[ -f "$lcm_jar" ]] || { echo "lcm-spy: $lcm_jar not found (the lcm wheel ships it): make setup" >&2; exit 2; }
lcm_gen="$(dirname "$py")/lcm-gen"
rm -rf "$out/java" && mkdir -p "$out/java/src" "$out/java/classes"
"$lcm_gen" --java --jpath "$out/java/src" "$repo"/protocol/lcm/*.lcm
mapfile -t sources < <(find "$out/java/src" -name '*.java' | sort)
javac -nowarn -cp "$lcm_jar" -d "$out/java/classes" "${sources[@]}"
jar cf "$out/allegro_lcm.jar" -C "$out/java/classes" .
echo "$out/allegro_lcm.jar"
