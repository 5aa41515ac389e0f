"""The radio model file, ``rgbw.radio-model/2``: one msgpack map, no pickles (docs/radio.md).

Version 2 added ``params.radius_folds`` and ``position_radius``; version 1 files are still read
(with ``radius_folds`` 0 and no radius).

Layout (arrays are ``{"dtype": "<f8", "shape": [...], "data": bin}``, see :mod:`.arrays`; a
*machine* is ``{"mean", "scale", "support", "coef": array, "intercept", "gamma": float}``,
see :mod:`.rbf`)::

    schema            "rgbw.radio-model/2"
    site              site id the model was fitted for
    site_fingerprint  Site.fingerprint() of that site (geometry digest)
    antennas          [antenna id, ...]   — the column order of every per-antenna array
    params            {lags, correction_fit, window_ms, noise_m, quantiles, bound_k,
                       min_half_width_m, svc_c, svc_gamma, svc_balanced, svc_grid, svr_c,
                       max_train, folds, fingerprint_cell_m, seed, radius_folds}
    rss0, beta        array (α,)          — Eq. 3 constants of the site at fitting time
    a, b              array (α,)          — power-regression coefficients (§3.1)
    fill              array (α,)          — stand-in radius of a missing reading (Eq. 4)
    r_max             float               — feature clip, metres
    noise             {"temporal": [machine × α], "current": [machine × α]}
    bounds            {"none"|"current"|"temporal": [[lo machine, hi machine] × α]}
    fingerprints      {"xy": array (m, 2), "rss": array (m, α), NaN stored as -999}
    info              {samples, devices, noise_share: [float × α]}
    position_radius   {m, quantile, samples, folds, median_m} or nil — the W-only position
                      radius (:mod:`.position_radius`; nil: not measured)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from rgbw_service.errors import ModelError
from rgbw_service.radio.arrays import field, pack_array, unpack_array
from rgbw_service.radio.model import NOISE_MODES, RadioModel
from rgbw_service.radio.params import ModelParams
from rgbw_service.radio.position_radius import PositionRadius
from rgbw_service.radio.rbf import RbfMachine
from rgbw_service.recording.writer import reason, write_atomically
from rgbw_service.site.model import Site

SCHEMA = "rgbw.radio-model/2"
SCHEMA_V1 = "rgbw.radio-model/1"
"""Still read: no ``radius_folds`` in its params, no ``position_radius``."""
_NAN_RSS = -999.0  # stands for "not heard" in fingerprint RSS (arrays must be finite)
MAX_FILE_BYTES = 200 * 1024 * 1024


def model_payload(model: RadioModel) -> dict[str, Any]:
    """The msgpack map of a fitted model."""
    p = model.params
    return {
        "schema": SCHEMA,
        "site": model.site_id,
        "site_fingerprint": model.site_fingerprint,
        "antennas": list(model.antenna_ids),
        "params": {
            "lags": p.lags,
            "correction_fit": p.correction_fit,
            "window_ms": p.window_ms,
            "noise_m": p.noise_m,
            "quantiles": list(p.quantiles),
            "bound_k": p.bound_k,
            "min_half_width_m": p.min_half_width_m,
            "svc_c": p.svc_c,
            "svc_gamma": p.svc_gamma,
            "svc_balanced": p.svc_balanced,
            "svc_grid": p.svc_grid,
            "svr_c": p.svr_c,
            "max_train": p.max_train,
            "folds": p.folds,
            "fingerprint_cell_m": p.fingerprint_cell_m,
            "seed": p.seed,
            "radius_folds": p.radius_folds,
        },
        "rss0": pack_array(model.rss0_),
        "beta": pack_array(model.beta_),
        "a": pack_array(model.a_),
        "b": pack_array(model.b_),
        "fill": pack_array(model.fill_),
        "r_max": float(model.r_max_),
        "noise": {k: [m.to_dict() for m in v] for k, v in model.noise_.items()},
        "bounds": {
            k: [[lo.to_dict(), hi.to_dict()] for lo, hi in v] for k, v in model.bounds_.items()
        },
        "fingerprints": {
            "xy": pack_array(model.ref_xy_),
            "rss": pack_array(np.where(np.isfinite(model.ref_rss_), model.ref_rss_, _NAN_RSS)),
        },
        "info": dict(model.info_),
        "position_radius": _radius_payload(model.position_radius_),
    }


def _radius_payload(pr: PositionRadius | None) -> dict[str, Any] | None:
    if pr is None:
        return None
    return {
        "m": pr.m,
        "quantile": pr.quantile,
        "samples": pr.samples,
        "folds": pr.folds,
        "median_m": pr.median_m,
    }


def _radius(data: Any, where: str) -> PositionRadius | None:
    if data is None:
        return None
    if not isinstance(data, dict):
        raise ModelError(f"{where}: expected a map or nil, got {type(data).__name__}")
    floats = {k: float(field(data, k, where, float)) for k in ("m", "quantile", "median_m")}
    ints = {k: int(field(data, k, where, int)) for k in ("samples", "folds")}
    if not all(math.isfinite(v) for v in floats.values()) or floats["m"] <= 0:
        raise ModelError(f"{where}.m: expected a positive radius, metres, got {floats['m']}")
    if not 0 < floats["quantile"] < 1:
        raise ModelError(f"{where}.quantile: expected a share in (0, 1), got {floats['quantile']}")
    if ints["samples"] < 1 or ints["folds"] < 2:
        raise ModelError(
            f"{where}: expected samples ≥ 1 and folds ≥ 2, got {ints['samples']} and "
            f"{ints['folds']}"
        )
    return PositionRadius(
        m=floats["m"],
        quantile=floats["quantile"],
        samples=ints["samples"],
        folds=ints["folds"],
        median_m=floats["median_m"],
    )


def save_model(model: RadioModel, path: str | Path) -> None:
    """Write ``model`` to ``path`` atomically (a temporary file renamed into place: an
    existing file stays whole until the new one is). A write that fails (a full disk, a
    directory that cannot be written) leaves no partial file and raises ModelError naming the
    file and the cause."""
    data = msgpack.packb(model_payload(model), use_bin_type=True)
    p = Path(path)
    try:
        write_atomically(p, data)
    except OSError as exc:
        raise ModelError(
            f"{p}: cannot write the model file: {reason(exc)} (an existing file is left as it was)"
        ) from None


def _params(data: Any, *, v1: bool) -> ModelParams:
    w = "params"
    q = field(data, "quantiles", w, list)
    if len(q) != 2 or not all(isinstance(v, int | float) for v in q):
        raise ModelError(f"params.quantiles: expected two numbers, got {q!r}")
    ints = ("lags", "window_ms", "bound_k", "max_train", "folds", "seed")
    floats = ("noise_m", "min_half_width_m", "svc_c", "svc_gamma", "svr_c", "fingerprint_cell_m")
    kw: dict[str, Any] = {k: int(field(data, k, w, int)) for k in ints}
    kw["radius_folds"] = 0 if v1 else int(field(data, "radius_folds", w, int))
    kw.update({k: bool(field(data, k, w, bool)) for k in ("svc_balanced", "svc_grid")})
    kw.update({k: float(field(data, k, w, float)) for k in floats})
    fit = field(data, "correction_fit", w, str)
    if fit not in ("inverse", "forward"):
        raise ModelError(f"params.correction_fit: expected 'inverse' or 'forward', got {fit!r}")
    try:
        return ModelParams(correction_fit=fit, quantiles=(float(q[0]), float(q[1])), **kw)
    except ValueError as exc:
        raise ModelError(f"params: {exc}") from None


def _machines(data: Any, where: str, alpha: int, d: int) -> list[RbfMachine]:
    if not isinstance(data, list) or len(data) != alpha:
        raise ModelError(f"{where}: expected a list of {alpha} machines, got {data!r:.60}")
    out = []
    for j, m in enumerate(data):
        try:
            mach = RbfMachine.from_dict(m, f"{where}.{j}")
        except ValueError as exc:
            if isinstance(exc, ModelError):
                raise
            raise ModelError(f"{where}.{j}: {exc}") from None
        if mach.n_features != d:
            raise ModelError(f"{where}.{j}: expected {d} features, got {mach.n_features}")
        out.append(mach)
    return out


def parse_model(data: Any, site: Site, *, source: str = "model") -> RadioModel:
    """Validate a decoded model map against ``site``; raises ModelError naming the field."""
    if not isinstance(data, dict):
        raise ModelError(f"{source}: expected a msgpack map, got {type(data).__name__}")
    schema = data.get("schema")
    if schema not in (SCHEMA, SCHEMA_V1):
        raise ModelError(
            f"{source}: schema: expected {SCHEMA!r} or {SCHEMA_V1!r}, got {schema!r} (refit with "
            "rgbw calibrate)"
        )
    v1 = schema == SCHEMA_V1
    sid = field(data, "site", source, str)
    fp = field(data, "site_fingerprint", source, str)
    if sid != site.site or fp != site.fingerprint():
        raise ModelError(
            f"{source}: fitted for site {sid!r} (fingerprint {fp}), but this is site "
            f"{site.site!r} (fingerprint {site.fingerprint()}); run rgbw calibrate for it"
        )
    ant = field(data, "antennas", source, list)
    if tuple(ant) != site.antenna_ids:
        raise ModelError(f"{source}: antennas: expected {list(site.antenna_ids)}, got {ant!r}")
    alpha = len(ant)
    params = _params(field(data, "params", source, dict), v1=v1)
    m = RadioModel(params=params)
    m.site_id_, m.site_fingerprint_, m.antenna_ids_ = sid, fp, tuple(ant)
    vec: dict[str, np.ndarray] = {}
    for name in ("rss0", "beta", "a", "b", "fill"):
        arr = unpack_array(field(data, name, source), f"{source}.{name}", ndim=1)
        if arr.shape != (alpha,):
            raise ModelError(f"{source}.{name}: expected shape ({alpha},), got {arr.shape}")
        vec[name] = arr
    if np.any(vec["a"] <= 0) or np.any(vec["b"] <= 0):
        raise ModelError(f"{source}.a, b: expected positive coefficients")
    m.rss0_, m.beta_, m.a_, m.b_, m.fill_ = (vec[k] for k in ("rss0", "beta", "a", "b", "fill"))
    m.r_max_ = float(field(data, "r_max", source, float))
    noise = field(data, "noise", source, dict)
    m.noise_ = {}
    for name, lags in (("temporal", params.lags), ("current", 1)):
        where = f"{source}.noise.{name}"
        m.noise_[name] = tuple(
            _machines(field(noise, name, f"{source}.noise"), where, alpha, 2 * alpha * lags)
        )
    bounds = field(data, "bounds", source, dict)
    m.bounds_ = {}
    for mode in NOISE_MODES:
        where = f"{source}.bounds.{mode}"
        pairs = field(bounds, mode, f"{source}.bounds", list)
        if len(pairs) != alpha or not all(isinstance(pr, list) and len(pr) == 2 for pr in pairs):
            raise ModelError(f"{where}: expected {alpha} [lo, hi] pairs")
        lo = _machines([pr[0] for pr in pairs], f"{where}.lo", alpha, 1)
        hi = _machines([pr[1] for pr in pairs], f"{where}.hi", alpha, 1)
        m.bounds_[mode] = tuple(zip(lo, hi, strict=True))
    fpr = field(data, "fingerprints", source, dict)
    m.ref_xy_ = unpack_array(field(fpr, "xy", f"{source}.fingerprints"), "fingerprints.xy", ndim=2)
    rss = unpack_array(field(fpr, "rss", f"{source}.fingerprints"), "fingerprints.rss", ndim=2)
    if m.ref_xy_.shape[1:] != (2,) or rss.shape != (m.ref_xy_.shape[0], alpha):
        raise ModelError(f"{source}.fingerprints: expected xy (m, 2), rss (m, {alpha})")
    m.ref_rss_ = np.where(rss <= _NAN_RSS + 1.0, np.nan, rss)
    info = data.get("info", {})
    m.info_ = dict(info) if isinstance(info, dict) else {}
    if not v1:
        if "position_radius" not in data:
            raise ModelError(f"{source}.position_radius: field required (a map or nil)")
        m.position_radius_ = _radius(data["position_radius"], f"{source}.position_radius")
    if not math.isfinite(m.r_max_) or m.r_max_ <= 0:
        raise ModelError(f"{source}.r_max: expected a positive number, got {m.r_max_}")
    return m


def read_model(path: str | Path, site: Site) -> RadioModel:
    """Read and validate a model file (see :func:`parse_model`)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ModelError(f"{p}: {size} bytes; a model file is at most {MAX_FILE_BYTES}")
        raw = p.read_bytes()
    except OSError as exc:
        raise ModelError(f"{p}: cannot read the model file: {exc.strerror}") from None
    try:
        data = msgpack.unpackb(raw, raw=False, strict_map_key=True)
    except (
        ValueError,
        TypeError,
        msgpack.ExtraData,
        msgpack.FormatError,
        msgpack.StackError,
    ) as exc:
        reason = str(exc) or type(exc).__name__  # some msgpack errors carry no text
        raise ModelError(f"{p}: not a msgpack model file ({reason})") from None
    return parse_model(data, site, source=str(p))
