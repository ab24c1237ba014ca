#!/usr/bin/env bash
# Copies the study's headline tables (convergence, claims and endings) from results/study-town07/report.md
# into the README between its study markers, so the README shows what the committed report says.
# trainer/tests/study_results.rs fails when the two differ. Run after committing study results.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 - <<'PY'
import re, pathlib
rep = pathlib.Path("results/study-town07/report.md").read_text()
readme = pathlib.Path("README.md")
text = readme.read_text()
def section(title):
    m = re.search(r"^## " + re.escape(title) + r"\n(.*?)(?=^## |\Z)", rep, re.S | re.M)
    if not m:
        raise SystemExit(f"report.md has no '## {title}' section")
    return m.group(1).strip()
header = rep.splitlines()[2].strip().replace("rebuilds this file from DIR", "rebuilds report.md from DIR")
body = "\n\n".join([header, "### Convergence", section("Convergence"),
                    "### Against the paper", section("Against the paper's headline results (SPEC §8)"),
                    "### How the evaluation episodes ended", section("How the evaluation episodes ended")])
begin, end = "<!-- study:begin -->", "<!-- study:end -->"
if begin not in text or end not in text:
    raise SystemExit(f"README.md lacks the {begin} ... {end} markers")
pre, rest = text.split(begin, 1)
_, post = rest.split(end, 1)
tmp = readme.with_suffix(".md.tmp")
tmp.write_text(pre + begin + "\n" + body + "\n" + end + post)
tmp.replace(readme)
print("README.md: study tables copied from results/study-town07/report.md")
PY
