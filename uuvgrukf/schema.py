"""What ``evaluate`` writes (DESIGN §8): file names, the summary's kind and version, the tables' columns.

Its own module so that readers of evaluate output (``report``, ``api.load_run``) need not import the simulator.
"""

from __future__ import annotations

from uuvgrukf.analysis.estimate import AGE_METRICS, ESTIMATE_METRICS
from uuvgrukf.analysis.metrics import FOLLOWER_METRICS, METRICS, QUANTITIES

RUN_SCHEMA_VERSION = 5  # 2: the leader-estimate, phase and packet-age metrics (analysis.estimate); 3: min_depth_m,
# the per-follower manoeuvre phase and the age of information; 4: packet timing (the AoI counts from the stamp), the
# time series' aoi_s and packet_* columns, summary "link" for every channel kind; 5: the current each vehicle felt
# (the time series' current_n, current_e, current_d) and summary "current" (issue 23)
RUN_KIND = "uuvgrukf-evaluate"
OUTPUTS = ("timeseries.parquet", "metrics.parquet", "config.yaml", "summary.json")  # summary.json last
METRIC_COLUMNS = ("episode", "estimator", "vehicle", "quantity", *METRICS, *FOLLOWER_METRICS, *ESTIMATE_METRICS,
                  *AGE_METRICS)  # the per-follower metrics repeat over the follower's quantity rows
TAU_COLUMNS = ("tau_surge", "tau_sway", "tau_heave", "tau_pitch", "tau_yaw")  # applied tau [N, N m] (plant=hydro)
CURRENT_COLUMNS = ("current_n", "current_e", "current_d")  # V_c^n at the vehicle, at its own depth [m/s]
TIMESERIES_COLUMNS = (
    "episode", "estimator", "vehicle", "t", *QUANTITIES, *(f"e_{q}" for q in QUANTITIES),
    *(f"hat_{q}" for q in QUANTITIES), "yaw_cmd", "dive_cmd", "broadcast", "received", *TAU_COLUMNS, "saturated",
    *CURRENT_COLUMNS, "aoi_s", "packet_delay_s", "packet_arrival_t", "packet_range_m", "packet_snr_db", "packet_fused",
    "packet_relayed", "packet_lost_cause", "packet_direct_cause",
)
