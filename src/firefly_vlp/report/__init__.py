"""Reports: figures, tables and one self-contained ``index.html`` per campaign or bound.

================== ============================================================================
module             makes
================== ============================================================================
``write``          the report folders, written whole or not at all (:func:`~.write.write_report`,
                   :func:`~.write.write_bounds_report`, :func:`~.write.write_campaigns_report`)
``figures``        each figure on its own matplotlib Figure, rendered to PNG and SVG
``tables``         the Markdown tables (flights, settings, bounds)
``html``           the self-contained page
``plots_style``    the style every figure shares (one colour and marker per method, gaps)
``plots_flight``   figures of one flight
``plots_campaign`` figures of a campaign's errors
``plots_bounds``   the CRLB and ambiguity maps
================== ============================================================================
"""
