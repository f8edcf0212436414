"""The mission report and the plan / inspect pictures.

Modules: fig_inspect, fig_plan, fig_report, report, report_data.
"""
