"""The paper's benchmark protocol: trials, metrics and the evaluation of a controller on them."""
