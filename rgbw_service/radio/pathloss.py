"""Log-distance path loss: the closed-form radius of the paper's Eqs. 2–3.

    RSS = RSS₀ − 10 β log₁₀(r / r₀)                (Eq. 2)
    r   = r₀ · 10^((RSS₀ − RSS) / (10 β))           (Eq. 3)

with r₀ = 1 m the reference distance, RSS₀ the RSS at r₀ (``rss0`` in ``site.json``) and β the
path-loss exponent (``beta``; the paper uses β = 3.5).
"""

from __future__ import annotations

import numpy as np

R0_M = 1.0


def closed_form_radius(
    rss: np.ndarray | float, rss0: np.ndarray | float, beta: np.ndarray | float, r0: float = R0_M
) -> np.ndarray:
    """Eq. 3: the radius (m) whose nominal path loss gives ``rss`` (dBm); broadcasts."""
    rss = np.asarray(rss, dtype=float)
    # Eq. 3: r = r0 · 10^((RSS0 − RSS) / (10 β))
    return np.asarray(r0 * np.power(10.0, (np.asarray(rss0) - rss) / (10.0 * np.asarray(beta))))


def path_loss_rss(
    r: np.ndarray | float, rss0: np.ndarray | float, beta: np.ndarray | float, r0: float = R0_M
) -> np.ndarray:
    """Eq. 2: the RSS (dBm) at distance ``r`` (m) under the log-distance law; broadcasts."""
    r = np.maximum(np.asarray(r, dtype=float), 1e-6)
    # Eq. 2: RSS = RSS0 − 10 β log10(r / r0)
    return np.asarray(np.asarray(rss0) - 10.0 * np.asarray(beta) * np.log10(r / r0))
