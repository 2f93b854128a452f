"""Self-contained HTML reports of fits and diagnoses: the page builder (:mod:`sysid.report.html`)."""
