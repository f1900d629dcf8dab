# An inclusive range of sequence numbers.

# First sequence number in the range.
uint64 first
# Last sequence number in the range (>= first).
uint64 last
