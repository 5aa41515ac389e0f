"""The scene simulator (``rgbw simulate``): crowds, silhouettes and RSS as in the paper's §6.1.

No RGB-W data set can be downloaded, so the simulator is the data set. The model and every
parameter are documented in ``docs/simulator.md``.
"""

from rgbw_service.sim.config import (
    EPOCH_MS,
    CrowdParams,
    ForegroundParams,
    RadioParams,
    SimConfig,
)
from rgbw_service.sim.scene import META, META_SCHEMA, SimItem, clean_masks, generate, simulate
from rgbw_service.sim.stats import Fig2Stats, fig2_statistics
from rgbw_service.sim.video import (
    VideoFrame,
    VideoParams,
    render_video,
    video_frames,
    write_video,
)

__all__ = [
    "EPOCH_MS",
    "META",
    "META_SCHEMA",
    "CrowdParams",
    "Fig2Stats",
    "ForegroundParams",
    "RadioParams",
    "SimConfig",
    "SimItem",
    "VideoFrame",
    "VideoParams",
    "clean_masks",
    "fig2_statistics",
    "generate",
    "render_video",
    "simulate",
    "video_frames",
    "write_video",
]
