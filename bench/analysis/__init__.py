"""Analysis of recorded runs: scores, fits, predictions, reports, re-scoring (replay)."""
