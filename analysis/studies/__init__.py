"""Studies: experiments that investigate a question the figures raise, with their own data
producers and diagnostics (docs/studies/). :mod:`analysis.studies.divergence`: divergence
against library size (paper §4)."""
