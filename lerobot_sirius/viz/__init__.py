"""Views of Sirius datasets: rerun recordings (timelines, workload, rollouts) and static figures."""
