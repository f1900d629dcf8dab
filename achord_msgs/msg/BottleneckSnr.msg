# The best route from one mesh member (or a hypothetical position) to the base.

# Comms classes (same values as IrmNode.COMMS_*).
uint8 COMMS_NONE=0
uint8 COMMS_WEAK=1
uint8 COMMS_STRONG=2

# Id of the member the route starts at ("?" for a hypothetical position).
string node_id
# SNR of the weakest link on the route, in dB (-inf without any route to base).
float64 snr_db
# One of COMMS_*, from snr_db and the strong/weak thresholds.
uint8 comms_class
# Shannon spectral efficiency of the weakest link, log2(1 + SNR), in bit/s/Hz.
float64 spectral_efficiency_bps_per_hz
# Member ids from node_id to the base, inclusive (empty without a route).
string[] route
# SNR of each hop route[k] -> route[k + 1], in dB.
float64[] link_snr_db
# True where that hop's SNR was measured (and fresh), false where it is the model's prediction.
bool[] link_measured
