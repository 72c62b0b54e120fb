"""``lerobot-sirius study``: the paper's comparisons and ablations over seeds, resumable, one report."""
