"""The shape of the kernel package: small modules by concern, one way into the buffers, closed vocabularies."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mslms.control.kernels import codes, layout
from mslms.control.kernels.buffers import PARAMETERS, STATE_SECTIONS, KernelBuffers

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "mslms" / "control" / "kernels"
#: raw access to a controller's buffers (built from pieces so that this file does not match itself)
RAW = re.compile(r"\._" + r"ib\[|\._" + r"fb\[|\._" + r"section\(|\bctrl\._" + r"ib\b|\bc\._" + r"ib\b")


@pytest.mark.parametrize("path", sorted(PACKAGE.glob("*.py")), ids=lambda p: p.name)
def test_kernel_modules_stay_small(path):
    assert len(path.read_text().splitlines()) <= 400, f"{path.name}: split it by concern"


def test_nothing_outside_the_package_indexes_the_buffers():
    hits = []
    for top in ("mslms", "tests", "scripts"):
        for path in (REPO / top).rglob("*.py"):
            if PACKAGE in path.parents:
                continue
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if RAW.search(line):
                    hits.append(f"{path.relative_to(REPO)}:{i}: {line.strip()}")
    assert not hits, "use KernelBuffers (controller.kernel) instead:\n" + "\n".join(hits)


@pytest.mark.parametrize("enum", codes.VOCABULARIES, ids=lambda e: e.__name__)
def test_vocabularies_are_dense_codes_from_zero(enum):
    """Codes 0 .. n-1, each once: they index nothing by position, but a gap would be a code nobody handles."""
    assert sorted(int(m) for m in enum) == list(range(len(enum)))


ALIASES = [
    ("FF_", codes.FeedforwardRule),
    ("FB_", codes.FeedbackLaw),
    ("PRED_", codes.Predictor),
    ("ONL_", codes.OnlineScheme),
    ("RF_", codes.RefitStage),
    ("LOOP_", codes.BlockLoop),
]


@pytest.mark.parametrize(("prefix", "enum"), ALIASES, ids=[p for p, _ in ALIASES])
def test_the_int_aliases_are_the_members(prefix, enum):
    """The kernels branch on int aliases (numba freezes ints): each is its member's code."""
    for m in enum:
        assert getattr(codes, prefix + m.name) == int(m)


@pytest.mark.parametrize("reason", [r for r in codes.DivergenceReason if r], ids=lambda r: r.name)
def test_every_divergence_reason_has_words(reason):
    assert codes.DIVERGENCE_TEXT[reason]


@pytest.mark.parametrize("why", [w for w in codes.SensorIsolation if w], ids=lambda w: w.name)
def test_every_isolation_reason_has_words(why):
    assert codes.SENSOR_ISOLATION_TEXT[why]


def test_online_scheme_names():
    assert codes.OnlineScheme.from_name("cleaned") is codes.OnlineScheme.CLEANED
    with pytest.raises(ValueError, match="valid: off, eriksson, cleaned"):
        codes.OnlineScheme.from_name("kalman")


def _buffers(**kw):
    base = dict(n_act=1, n_refs=1, n_err=1, taps=2, model_taps=1, ref_history=2, ff_rule=1, fb_law=0, filtered=False)
    return KernelBuffers(**(base | kw))


@pytest.mark.parametrize(("key", "value"), [("ff_rule", 7), ("fb_law", 3), ("predictor", 9), ("online", 4)])
def test_unknown_codes_are_refused_when_the_buffers_are_built(key, value):
    with pytest.raises(ValueError, match=f"{key} must be one of"):
        _buffers(**{key: value})


def test_named_sections_and_parameters():
    k = _buffers()
    assert k.view("w").shape == (1, 1, 2)
    k.set_parameters(mu=0.25)
    assert k.parameter("mu") == 0.25
    with pytest.raises(KeyError, match="valid:"):
        k.section("weights")
    with pytest.raises(KeyError, match="valid:"):
        k.set_parameters(step=1.0)
    assert set(STATE_SECTIONS) <= set(layout.State._fields)
    assert len(set(PARAMETERS.values())) == len(PARAMETERS) and max(PARAMETERS.values()) < layout.N_PAR
    k.section("w")[:] = 1.0
    k.reset({})
    assert not np.any(k.section("w"))


def test_online_settings_are_every_settings_slot():
    """The settings by name cover exactly the slots below the first state slot (settings never mix with
    the counters)."""
    assert sorted(layout.ONLINE_SETTINGS.values()) == list(range(layout.O_FIRST_STATE))
