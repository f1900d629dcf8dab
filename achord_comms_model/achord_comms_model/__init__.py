"""ACHORD comms model: propagation, mesh bottleneck SNR, connectivity maps and the IRM."""
