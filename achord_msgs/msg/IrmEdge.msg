# A connection between two IRM nodes, as a last-writer-wins record keyed by its two ends.

# Id of one end (order does not matter: the pair is the key).
string a
# Id of the other end.
string b
# Travel cost between the ends, in metres of driving (>= 0).
float64 cost_m
# False: known to be blocked (kept so the block wins over older records of the edge).
bool traversable
# Robot id of the writer (second key of the last-writer-wins order).
string origin
# Time of the write (first key of the last-writer-wins order).
builtin_interfaces/Time stamp
# True: the edge was deleted (tombstone).
bool deleted
