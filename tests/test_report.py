"""granflow report: every figure of the reference's set, as a non-blank PNG on a page that
a real browser (headless Chromium) loads completely.

The synthetic drum Dataset (tests/_synthetic_fields.py) has a well-formed bed and flowing
layer, so every analysis must succeed on it and every figure must be written; a Dataset
where a fit cannot succeed must give a captioned note instead of a crash; a real (tiny)
simulated run must give the full page through the command line.
"""

from __future__ import annotations

import html.parser
import json
import pathlib
import re
import shutil
import subprocess

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr
from _synthetic_fields import drum_dataset, sweep_dataset

from granflow.report import FIGURES, report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _observables() -> xr.Dataset:
    """Settling series relaxing exponentially to a steady level (analytic)."""
    t = np.linspace(0.0, 1.0, 101)
    relax = np.exp(-t / 0.1)
    com = np.column_stack([0.0 * t, 0.006 + 0.0 * t, -0.03 + 0.01 * relax])
    return xr.Dataset(
        {
            "head": ("time", 0.02 + 0.02 * relax, {"units": "m"}),
            "shoulder": ("time", 0.015 + 0.02 * relax, {"units": "m"}),
            "centre_of_mass": (("time", "i"), com, {"units": "m"}),
        },
        coords={"time": ("time", t, {"units": "s"}), "i": ["x", "y", "z"]},
        attrs={"drum_rpm": 35.0},
    )


def pixel_std(path: pathlib.Path) -> float:
    """Standard deviation of the grey levels (0..1) of a PNG: 0 for a blank image."""
    img = mpimg.imread(path)
    grey = img[..., :3].mean(axis=-1) if img.ndim == 3 else img
    return float(grey.std())


class _Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.notes, self.captions, self.body = [], [], [], {}
        self._in_caption = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        if tag == "figure" and "note" in (a.get("class") or ""):
            self.notes.append(a["id"])
        if tag == "figcaption":
            self._in_caption = True
            self.captions.append("")
        if tag == "body":
            self.body = a

    def handle_endtag(self, tag):
        if tag == "figcaption":
            self._in_caption = False

    def handle_data(self, data):
        if self._in_caption:
            self.captions[-1] += data


def parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


_CHECK = """<script>
window.addEventListener("load", function () {
  var im = document.images, ok = 0, bad = [];
  for (var k = 0; k < im.length; k++) {
    if (im[k].complete && im[k].naturalWidth > 0) { ok++; } else { bad.push(im[k].getAttribute("src")); }
  }
  document.body.setAttribute("data-total", im.length);
  document.body.setAttribute("data-loaded", ok);
  document.body.setAttribute("data-broken", bad.join(" "));
});
</script></body>"""


def browser_check(index: pathlib.Path, tmp_path: pathlib.Path) -> dict:
    """Load ``index`` in headless Chromium; return the body attributes its script set."""
    page = index.with_name("_browser_check.html")  # same folder: same relative image paths
    page.write_text(index.read_text(encoding="utf-8").replace("</body>", _CHECK), "utf-8")
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
        "--allow-file-access-from-files",
        "--virtual-time-budget=10000",
        "--dump-dom",
        page.as_uri(),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    body = parse(out.stdout).body
    assert body, f"chromium printed no page (rc {out.returncode}): {out.stderr[-2000:]}"
    return body


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return report(drum_dataset(n_time=4), out, observables=_observables())


def test_every_figure_is_written_and_not_blank(synthetic):
    assert [f.name for f in synthetic.figures] == list(FIGURES)
    assert not synthetic.notes, {f.name: f.note for f in synthetic.notes}
    for f in synthetic.figures:
        assert f.path == synthetic.index.parent / f"{f.name}.png" and f.path.is_file()
        # a blank (single-colour) PNG has std 0; a drawn map or plot is well above 0.02
        assert pixel_std(f.path) > 0.02, f.name


def test_index_shows_every_figure_with_its_caption(synthetic):
    page = parse(synthetic.index.read_text(encoding="utf-8"))
    assert page.images == [f"{name}.png" for name in FIGURES]
    assert page.notes == []
    assert len(page.captions) == len(FIGURES)
    assert "Fig. 5.2" in page.captions[0] and "Coaxiality" in page.captions[11]
    # the fitted numbers are on the page; the synthetic friction follows Jop's law exactly
    # (tests/_synthetic_fields.py), so its fit must find the constants it was built with
    fric = next(f for f in synthetic.figures if f.name == "friction_law").details
    jop = next(line for line in fric.splitlines() if line.startswith("jop"))
    got = {k: float(v) for k, v in re.findall(r"(mu1|mu2|I0) = ([-+.\deE]+) ±", jop)}
    want = {"mu1": np.tan(np.radians(20.9)), "mu2": np.tan(np.radians(32.76)), "I0": 0.279}
    assert got.keys() == want.keys()
    for k in want:  # printed to 4 significant digits
        assert got[k] == pytest.approx(want[k], rel=1e-3), k
    text = synthetic.index.read_text(encoding="utf-8")
    assert text.count('<pre class="details">') >= 5 and "RMSE" in text
    data = json.loads((synthetic.index.parent / "report.json").read_text(encoding="utf-8"))
    assert [f["name"] for f in data["figures"]] == list(FIGURES)
    assert [f["png"] for f in data["figures"]] == [f"{n}.png" for n in FIGURES]
    assert data["figures"][FIGURES.index("friction_law")]["details"] == fric


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")
def test_chromium_loads_every_image_and_notices_a_missing_one(synthetic, tmp_path):
    body = browser_check(synthetic.index, tmp_path)
    assert int(body["data-total"]) == len(FIGURES)
    assert int(body["data-loaded"]) == len(FIGURES), body.get("data-broken")
    # the check can fail: a missing PNG is reported as not loaded
    gone = synthetic.index.parent / "map_pressure.png"
    saved = gone.read_bytes()
    gone.unlink()
    try:
        body = browser_check(synthetic.index, tmp_path)
    finally:
        gone.write_bytes(saved)
    assert int(body["data-loaded"]) == len(FIGURES) - 1
    assert body["data-broken"] == "map_pressure.png"


def test_a_failing_analysis_becomes_a_captioned_note(tmp_path):
    ds = drum_dataset(n_time=2)
    # one bin of one snapshot keeps an inertial number: no law can be fitted to one point
    keep = xr.zeros_like(ds.inertial_number, dtype=bool)
    keep[0, 8, 6] = True
    ds["inertial_number"] = ds.inertial_number.where(keep)
    rep = report(ds, tmp_path, only=["map_pressure", "friction_law"])
    assert [f.name for f in rep.written] == ["map_pressure"]
    (note,) = rep.notes
    assert note.name == "friction_law" and note.note.startswith(
        "ValueError: no friction law could be fitted: linear ("
    )
    assert "too few bi" in note.note  # the laws' own reason is kept
    page = parse(rep.index.read_text(encoding="utf-8"))
    assert page.images == ["map_pressure.png"] and page.notes == ["friction_law"]
    assert "Not drawn for this data" in rep.index.read_text(encoding="utf-8")


def test_a_sweep_gets_the_panel_layout(tmp_path):
    rpms = (7, 14, 21, 28, 35, 42, 49, 56, 63)
    rep = report(sweep_dataset(rpms=rpms), tmp_path / "sweep", only=["map_speed", "surfaces"])
    single = report(drum_dataset(), tmp_path / "one", only=["map_speed"])
    assert not rep.notes, {f.name: f.note for f in rep.notes}
    wide = mpimg.imread(rep.written[0].path).shape
    narrow = mpimg.imread(single.written[0].path).shape
    # 3 x 3 panels of 3 in plus a colour bar, against one 5.2 in map
    assert wide[1] > 1.8 * narrow[1] and wide[0] > 1.8 * narrow[0]
    html_text = rep.index.read_text(encoding="utf-8")
    assert "7, 14, 21, 28, 35, 42, 49, 56, 63 rpm" in html_text


def _imported_modules(package: pathlib.Path) -> set[str]:
    """Every module a package's files import, lazily inside functions included."""
    import ast

    names = set()
    for path in package.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_report_and_sweep_are_independent():
    import granflow.report
    import granflow.sweep

    for pkg, other in ((granflow.report, "granflow.sweep"), (granflow.sweep, "granflow.report")):
        root = pathlib.Path(pkg.__file__).parent
        bad = sorted(m for m in _imported_modules(root) if m == other or m.startswith(other + "."))
        assert not bad, f"{pkg.__name__} imports {bad}"
    # the public names, from the package (gf.report is the package, its function report)
    import granflow as gf

    assert gf.report is granflow.report and gf.report.report is report
    assert set(granflow.report.__all__) == {"FIGURES", "Figure", "Report", "report", "add_parser"}


def test_report_input_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no-such\.h5: no such run file"):
        report(tmp_path / "no-such.h5", tmp_path)
    with pytest.raises(ValueError, match="window must be a positive number of snapshots, got 0"):
        report(drum_dataset(), tmp_path, window=0)
    with pytest.raises(ValueError, match=r"unknown figure name\(s\) \['map_sped'\]"):
        report(drum_dataset(), tmp_path, only=["map_sped"])


def test_cli_report_of_a_real_run(tmp_path, capsys):
    import granflow as gf
    from granflow.cli import main

    scene = gf.Scene.drum(rpm=35, drum_diameter=0.048, drum_length=0.009, fill=0.35, seed=1)
    run = tmp_path / "run.h5"
    gf.simulate(scene, run, duration=0.04, snapshot_every=1000, progress=False)
    out = tmp_path / "rep"
    assert main(["report", str(run), "-o", str(out), "--window", "5", "-q"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == str(out / "index.html")
    text = (out / "index.html").read_text(encoding="utf-8")
    page = parse(text)
    # the page states the field definitions derive() was given (the defaults here)
    assert "kinetic stress about the bin&#x27;s mean velocity" in text or (
        "kinetic stress about the bin's mean velocity" in text
    )
    assert "shear rate and I from the in-plane (x, z) block of D" in text
    # every figure is on the page: as an image, or as a note saying why not
    names = [s.removesuffix(".png") for s in page.images] + page.notes
    assert sorted(names) == sorted(FIGURES)
    for name in FIGURES:
        if name.startswith("map_") or name == "settling":
            assert f"{name}.png" in page.images, name  # real data always gives these
        if f"{name}.png" in page.images:
            assert pixel_std(out / f"{name}.png") > 0.02, name
    assert main(["report", str(tmp_path / "missing.h5")]) == 2
    assert "granflow report: error:" in capsys.readouterr().err


@pytest.mark.slow
def test_report_of_a_flowing_run_draws_every_figure(tmp_path):
    """The gallery's drum run (simulated once, ~1-3 min): no figure becomes a note.

    Its flowing layer is ~4 beads thick, so bins of 1.5 d resolve the slices.
    """
    from granflow.data import drum_run

    rep = report(drum_run(), tmp_path, bin_size=1.5)
    assert not rep.notes, {f.name: f.note for f in rep.notes}
    assert all(pixel_std(f.path) > 0.02 for f in rep.figures)
    text = rep.index.read_text(encoding="utf-8")
    assert "steady_state)" in text  # the transient was detected and left out
    if CHROMIUM is not None:
        body = browser_check(rep.index, tmp_path)
        assert int(body["data-loaded"]) == int(body["data-total"]) == len(FIGURES)
