"""Third-party localization methods: the entry points of the group ``rgbw.methods``.

Each test installs a temporary distribution (a ``*.dist-info`` directory with METADATA and
entry_points.txt, and the plugin's module) on ``sys.path``, with the registry reset to its
built-ins; the fixture puts the registry back as it was afterwards."""

from __future__ import annotations

import json
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from serve_fakes import T0, write_scene

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.methods import registry
from rgbw_service.sim import SimConfig, simulate
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.detectors import check_detector

# A plugin module: one method that detects one point per frame and counts its frames.
GOOD = """
    import numpy as np
    from rgbw_service.methods import MethodInfo, register

    FRAMES = []

    class Fixed:
        def localize(self, frame):
            FRAMES.append(frame.t)
            return np.array([[{x}, 3.0]])

    register(MethodInfo({name!r}, "qa plugin: one fixed point", False, lambda site, m: Fixed()))
"""


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The registry with its built-ins only, not yet loaded, and ``tmp_path`` (where the tests
    install distributions) on sys.path; restored afterwards, plugin modules forgotten."""
    registry.available()  # the built-in modules register once per process: keep what they did
    of_plugins = getattr(registry, "_PLUGIN_OF", {})
    builtins = {n: i for n, i in registry._REGISTRY.items() if n not in of_plugins}
    monkeypatch.setattr(registry, "_REGISTRY", builtins)
    monkeypatch.setattr(registry, "_PLUGIN_OF", {}, raising=False)
    monkeypatch.setattr(registry, "_FAILED", [], raising=False)
    monkeypatch.setattr(registry, "_loaded", False)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in [m for m in sys.modules if m.startswith("qa_plugin_")]:
        del sys.modules[name]


def install(root: Path, dist: str, entry_points: dict[str, str], modules: dict[str, str]) -> None:
    """A distribution ``dist`` 0.1 with these ``rgbw.methods`` entry points and modules."""
    info = root / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[rgbw.methods]\n{lines}")
    for name, source in modules.items():
        (root / f"{name}.py").write_text(textwrap.dedent(source))


@pytest.fixture(scope="module")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny simulated recording: 2 people, 1 s."""
    return simulate(SimConfig(people=2, seconds=1.0, seed=5), tmp_path_factory.mktemp("crowd"))


def test_a_plugin_method_is_listed_and_runs_in_eval(
    plugins: Path, crowd: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    install(
        plugins,
        "qa-good",
        {"qa-fixed": "qa_plugin_good"},
        {"qa_plugin_good": GOOD.format(name="qa-fixed", x=2.0)},
    )
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    assert "qa-fixed: qa plugin: one fixed point" in " ".join(capsys.readouterr().out.split())
    assert main(["eval", str(crowd), "--method", "qa-fixed", "--json"]) == 0
    out, err = capsys.readouterr()
    res = json.loads(out)
    assert res["method"] == "qa-fixed" and res["frames"] > 0 and res["precision"] is not None
    assert len(sys.modules["qa_plugin_good"].FRAMES) == res["frames"]
    assert "warning" not in err
    assert main(["eval", str(crowd), "--method", "qa-nope"]) == 2
    assert "known: " in (err := capsys.readouterr().err) and "qa-fixed" in err


def test_plugins_load_after_the_builtins_sorted_by_entry_point_name(plugins: Path) -> None:
    """Three plugins in two distributions; the second module is named by a callable."""
    install(plugins, "qa-z", {"zeta": "qa_plugin_z"}, {"qa_plugin_z": GOOD.format(name="z", x=1)})
    setup = "def setup():\n" + textwrap.indent(textwrap.dedent(GOOD.format(name="a", x=1)), "    ")
    install(
        plugins,
        "qa-a",
        {"beta": "qa_plugin_b", "alpha": "qa_plugin_a:setup"},
        {"qa_plugin_a": setup, "qa_plugin_b": GOOD.format(name="b", x=1)},
    )
    names = list(registry.available())
    assert names[-3:] == ["a", "b", "z"]
    assert names[:3] == ["trilateration", "fingerprinting", "ring-only"]  # built-ins first
    assert registry.failed_plugins() == ()


def test_a_broken_plugin_is_left_out_with_one_line_and_its_methods_refused_by_name(
    plugins: Path, crowd: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = """
        from rgbw_service.methods import MethodInfo, register
        register(MethodInfo("qa-half", "registered before the failure", False, None))
        import qa_plugin_missing_dependency
    """
    install(plugins, "qa-broken", {"qa-broken": "qa_plugin_broken"}, {"qa_plugin_broken": broken})
    install(
        plugins,
        "qa-good",
        {"qa-fixed": "qa_plugin_good"},
        {"qa_plugin_good": GOOD.format(name="qa-fixed", x=2.0)},
    )
    assert main(["eval", str(crowd), "--method", "qa-fixed", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["method"] == "qa-fixed"
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("rgbw: warning: method plugin 'qa-broken' (distribution qa-broken")
    assert "0.1, qa_plugin_broken" in lines[0]
    assert "ModuleNotFoundError: No module named 'qa_plugin_missing_dependency'" in lines[0]
    assert "qa-half" not in registry.available()  # what it did register is taken back
    for name in ("qa-broken", "qa-half"):  # the entry point's name, a name it registered
        assert main(["eval", str(crowd), "--method", name]) == 2
        err = capsys.readouterr().err.splitlines()[-1]
        assert err.startswith(f"rgbw eval: error: --method: method {name!r} comes from plugin ")
        assert "'qa-broken' (distribution qa-broken 0.1, qa_plugin_broken), which failed" in err
    assert main(["eval", str(crowd), "--method", "other"]) == 2
    err = capsys.readouterr().err.splitlines()[-1]
    assert "unknown method 'other'" in err and "plugin 'qa-broken'" in err
    assert "failed to load and may provide it: ModuleNotFoundError" in err
    # a tracked run's --detector is looked up the same way
    with pytest.raises(InputError, match=r"--detector: method 'qa-half' comes from plugin "):
        check_detector("qa-half")


def test_a_plugin_cannot_take_a_builtin_or_an_earlier_plugins_name(
    plugins: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cascade = registry._REGISTRY["cascade"]
    install(
        plugins, "qa-a", {"a": "qa_plugin_a"}, {"qa_plugin_a": GOOD.format(name="cascade", x=1)}
    )
    install(plugins, "qa-b", {"b": "qa_plugin_b"}, {"qa_plugin_b": GOOD.format(name="mine", x=1)})
    install(plugins, "qa-c", {"c": "qa_plugin_c"}, {"qa_plugin_c": GOOD.format(name="mine", x=2)})
    methods = registry.available()
    assert methods["cascade"] is cascade
    assert "qa_plugin_b" in methods["mine"].factory.__module__
    a, c = capsys.readouterr().err.splitlines()
    assert "plugin 'a' (distribution qa-a 0.1, qa_plugin_a) failed to load" in a
    assert "method 'cascade' is a built-in method (rgbw_service.localize.methods)" in a
    assert "plugin 'c' (distribution qa-c 0.1, qa_plugin_c) failed to load" in c
    assert "'mine' is already registered by plugin 'b' (distribution qa-b 0.1" in c
    with pytest.raises(InputError, match=r"method 'a' comes from plugin 'a'.*built-in method"):
        registry.get("a")


def test_a_plugin_that_registers_nothing_is_reported(
    plugins: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    install(plugins, "qa-empty", {"qa-empty": "qa_plugin_empty"}, {"qa_plugin_empty": "X = 1\n"})
    install(plugins, "qa-typo", {"qa-typo": "qa_plugin_empty:nothing here"}, {})
    registry.available()
    empty, typo = capsys.readouterr().err.splitlines()
    assert "plugin 'qa-empty'" in empty and "it registered no method" in empty
    assert "plugin 'qa-typo'" in typo and "is not a module or a module:callable" in typo


def test_rgbw_serve_runs_a_plugin_method(plugins: Path) -> None:
    """rgbw-serve looks its --method up in the registry: the plugin's localizer runs there."""
    from rgbw_service.cli.serve import build_parser, build_service
    from rgbw_service.transport.publisher import MemoryPublisher

    install(
        plugins,
        "qa-good",
        {"qa-fixed": "qa_plugin_good"},
        {"qa_plugin_good": GOOD.format(name="qa-fixed", x=2.0)},
    )
    write_scene(plugins / "scene", frames=2)
    args = ["--site", str(plugins / "scene" / "site.json"), "--method", "qa-fixed"]
    args += ["--identity", "none", "--no-warm-up", "--no-self-calibration"]
    service = build_service(build_parser().parse_args(args), MemoryPublisher())
    mask = np.zeros((120, 160), dtype=bool)
    people = service.engine.process(FrameBundle(T0, "cam0", mask))
    assert [(p.x, p.y) for p in people] == [(2.0, 3.0)]
