"""Sirius data: frame labels, round datasets, weighting, sampling, memory and workload."""
