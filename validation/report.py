"""The nightly report: one self-contained HTML file (figures inline as base64 PNG, no external file, script or
style sheet) and a JSON summary of the same content (plain Python).

The report dict (written as report.json):
    passed, date, commit, dirty, size, machine {...}, versions {...}, plan {...}, times {...},
    figures [metrics of validation/figure.py, each with its checks], drift [validation/drift.compare findings],
    failures [why the night failed, one line each]
"""
import base64
import html
import json
import math
import os

STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:1400px}table{border-collapse:collapse;margin:.5em 0 1.5em}
td,th{border:1px solid #bbb;padding:2px 6px;font-size:12px;vertical-align:top}th{background:#eee}
.pass{color:#080;font-weight:bold}.fail{color:#c00;font-weight:bold}.na{color:#a60}.adv{color:#777}
img{max-width:100%;border:1px solid #ddd}h2{margin-top:1.5em}code{font-size:12px}"""


def fmt(v, e=None):
    """A number (or list of numbers) with its error, short."""
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)
        s = ("%.4g" % v) if isinstance(v, float) else str(v)
        if e is not None and isinstance(e, (int, float)) and math.isfinite(e):
            s += " &plusmn; %.2g" % e
        return s
    return html.escape(str(v))


def _status(c):
    st = c["status"]
    if st == "info":
        return "<span class='adv'>info</span>"
    if st == "n/a":
        return "<span class='na'>n/a</span>"
    if not c["required"]:
        return "<span class='adv'>%s (advisory)</span>" % st
    return "<span class='%s'>%s</span>" % (st, st.upper() if st == "fail" else st)


def image_tag(path):
    if not path or not os.path.exists(path):
        return "<p><i>no image (%s)</i></p>" % html.escape(str(path))
    with open(path, "rb") as f:
        data = base64.b64encode(f.read()).decode()
    return "<img alt='%s' src='data:image/png;base64,%s'>" % (html.escape(os.path.basename(path)), data)


def _kv_table(d):
    return "<table>" + "".join("<tr><th>%s</th><td>%s</td></tr>" % (html.escape(str(k)), fmt(v) if not isinstance(v, dict) else
                                html.escape(json.dumps(v))) for k, v in d.items()) + "</table>"


def write_html(path, rep):
    verdict = "PASS" if rep["passed"] else "FAIL"
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>segforce nightly %s %s</title><style>%s</style></head><body>"
             % (verdict, html.escape(rep["date"]), STYLE)]
    parts.append("<h1>segforce nightly validation: <span class='%s'>%s</span></h1>" % (verdict.lower(), verdict))
    parts.append("<p>%s, commit <code>%s</code>%s, %s size; %s</p>" % (html.escape(rep["date"]), html.escape(rep["commit"]),
                 " (uncommitted changes)" if rep.get("dirty") else "", html.escape(rep["size"]),
                 html.escape(", ".join(rep["plan"]["figures"])) if rep["plan"]["figures"] else "no figures"))
    if rep["failures"]:
        parts.append("<h2>Why it failed</h2><ul>%s</ul>" % "".join("<li>%s</li>" % html.escape(f) for f in rep["failures"]))
    # the pass/fail table of every figure
    parts.append("<h2>Checks</h2><p>Required checks decide the night; advisory ones are shown (at smoke size every physics "
                 "check is advisory; the paper's printed numbers are required at paper size). Errors: standard errors for means "
                 "and slopes, error bars (standard deviations) for DEM-model agreement; see validation/checks.py.</p>")
    parts.append("<table><tr><th>figure</th><th>run</th><th>claim</th><th>value</th><th>paper</th><th>threshold</th><th>result</th><th>note</th></tr>")
    for m in rep["figures"]:
        if m.get("error"):
            parts.append("<tr><td>%s</td><td colspan=6 class='fail'>%s</td><td></td></tr>" % (m["figure"], html.escape(m["error"][:2000])))
        for c in m.get("checks", []):
            parts.append("<tr><td>%s (paper %s)</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td></tr>" % (
                c["figure"], c.get("paper_figure"), html.escape(c["run"] or "-"), html.escape(c["claim"]), fmt(c["value"], c.get("error")),
                fmt(c["paper"]), html.escape(c["threshold"] or ""), _status(c), html.escape(c.get("note") or "")))
    parts.append("</table>")
    hc = rep.get("hard_cases") or {}
    if hc.get("cases"):
        parts.append("<h2>Hard cases</h2><p>tests/hard/test_hard.py at %s size%s: each run must stay finite, with bounded speeds, "
                     "each sample's contacts shallow (99th percentile under 3 %% of d_s, mean under 1 %%, the deepest under 20 %%), "
                     "nothing escaping, every unreliable layer named with its reason, and its own outcome.</p>" % (html.escape(hc["size"]), ", --offload " + html.escape(hc["offload"]) if hc.get("offload") else ""))
        parts.append("<table><tr><th>case</th><th>what</th><th>spheres</th><th>deepest contact [% d_s]</th><th>99th percentile [% d_s]</th><th>mean [% d_s]</th>"
                     "<th>unreliable layers</th><th>wall [s]</th><th>result</th></tr>")
        for h in hc["cases"]:
            pct = lambda k: fmt(None if h.get(k) is None else 100 * h[k])
            parts.append("<tr><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td class='%s'>%s</td></tr>" % (
                html.escape(h["case"]), html.escape(h["what"]), fmt(h.get("particles")), pct("max_overlap_over_d_s"), pct("p99_overlap_over_d_s"),
                pct("mean_overlap_over_d_s"),
                "-" if h.get("layers") is None else "%d of %d" % (h["unreliable_layers"], h["layers"]), fmt(h["seconds"]),
                "pass" if h["passed"] else "fail", "pass" if h["passed"] else "FAIL"))
            if not h["passed"]:
                parts.append("<tr><td></td><td colspan=8><pre>%s</pre></td></tr>" % html.escape(h.get("output", "")))
        parts.append("</table>")
    if rep["drift"]:
        parts.append("<h2>Drift against the history</h2><table><tr><th>metric</th><th>tonight</th><th>reference (nights)</th><th>sigmas</th><th>result</th></tr>")
        for d in sorted(rep["drift"], key=lambda d: -d["sigmas"]):
            parts.append("<tr><td>%s</td><td>%s</td><td>%s (%d)</td><td>%.2f</td><td class='%s'>%s</td></tr>" % (
                html.escape(d["metric"]), fmt(d["value"], d["error"]), fmt(d["reference"], d["reference_error"]), d["nights"], d["sigmas"],
                "fail" if d["drift"] else "pass", "DRIFT" if d["drift"] else "ok"))
        parts.append("</table>")
    else:
        parts.append("<h2>Drift against the history</h2><p>No earlier night of this size to compare with.</p>")
    for m in rep["figures"]:
        parts.append("<h2>%s (paper's figure %s): %s</h2>" % (m["figure"], m.get("paper_figure"), "pass" if m.get("passed") else "FAIL"))
        parts.append(image_tag(m.get("image")))
    # runs, times, versions, machine
    parts.append("<h2>Runs</h2><table><tr><th>run</th><th>status</th><th>particles</th><th>samples</th><th>wall time of the run [min]</th><th>measured beside other work</th><th>directory</th></tr>")
    beside = {True: "yes (not used to plan)", False: "no", None: "not recorded (not used to plan)"}
    for r in rep.get("runs", []):
        parts.append("<tr><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td>%s</td><td><code>%s</code></td></tr>" % (
            html.escape(r["run"]), html.escape(r["status"]), fmt(r.get("particles")), fmt(r.get("samples")),
            fmt(None if r.get("wall_time_s") is None else r["wall_time_s"] / 60), beside[r.get("beside_other_work")],
            html.escape(r.get("dir") or "")))
    parts.append("</table>")
    parts.append("<h2>Plan and times</h2>" + _kv_table(dict(rep["plan"], **{"times": rep["times"]})))
    parts.append("<h2>Versions</h2>" + _kv_table(rep["versions"]))
    parts.append("<h2>Machine</h2>" + _kv_table(rep["machine"]))
    parts.append("</body></html>")
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(parts))
    os.replace(tmp, path)


def write_json(path, rep):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(rep, f, indent=1, allow_nan=False, default=str)
    os.replace(tmp, path)
