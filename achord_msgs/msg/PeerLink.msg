# The MM bridge's view of the link to one peer.

# Robot id of the peer.
string peer
# True while the peer answers (datagram ACKs or keepalives arrive).
bool connected
# Smoothed round-trip time, in seconds (NaN until measured).
float64 rtt_s
# Estimated datagram loss towards the peer, 0..1.
float64 loss
# Bytes of message payload delivered to the peer per second, smoothed.
float64 goodput_bytes_per_s
# Bytes handed to the bridge for this peer and not yet acknowledged hop by hop.
uint64 queued_bytes
# Rate the bridge may send to this peer now, in bytes per second (what senders should pace to).
float64 send_rate_bytes_per_s
# Tokens currently in the link's bucket, in bytes.
float64 tokens_bytes
# Signal-to-noise ratio of the link in dB (NaN when the radio does not report it).
float64 snr_db
# Seconds since anything was heard from the peer (inf if never).
float64 last_heard_age_s
# Rate the bridge estimates the path to the peer carries now, in wire bytes per second: it
# sends at the lower of this and budget_bytes_per_s (the budget until measured).
float64 path_rate_bytes_per_s
# Configured link budget towards the peer, in wire bytes per second.
float64 budget_bytes_per_s
# Smallest recent round-trip time (the path without queueing), in seconds (NaN until measured).
float64 min_rtt_s
