"""Analysis of evaluated runs: tables and figures, the sensitivity study's aggregation, the
delegation maps and the shortfall against the oracle."""
