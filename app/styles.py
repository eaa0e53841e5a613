"""The dashboard's style sheets (each shipped with the page: nothing is loaded from elsewhere)."""

__all__ = ["ALERT_CSS", "PECLET_CSS", "STATUS_CSS", "TABLE_CSS"]

#: the tables of the views (performance, comparison)
TABLE_CSS = """
table { border-collapse: collapse; font-size: 13px; }
:host(.fbr-table) th, :host(.fbr-table) td { border-bottom: 1px solid #ddd; padding: 3px 8px; text-align: right; }
:host(.fbr-table) th:first-child, :host(.fbr-table) td:first-child { text-align: left; }
"""

#: the message boxes (an HTML pane of escaped text, styled as Panel's Alert)
ALERT_CSS = """
.fbr-alert { padding: 10px 14px; border-radius: 4px; border: 1px solid; font-size: 14px; overflow-wrap: anywhere; }
.fbr-alert-danger { color: #58151c; background: #f8d7da; border-color: #f1aeb5; }
.fbr-alert-warning { color: #664d03; background: #fff3cd; border-color: #ffe69c; }
.fbr-alert-info { color: #055160; background: #cff4fc; border-color: #9eeaf9; }
"""

#: the Péclet number under the dispersion sliders
PECLET_CSS = ":host { font-size: 12px; color: #555; margin-top: -6px; }"

#: the status line and its busy mark (a CSS animation: no model changes while it spins)
STATUS_CSS = """
.fbr-status-line { font-size: 14px; line-height: 22px; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.fbr-spin { display: inline-block; width: 14px; height: 14px; margin: 0 8px -2px 2px; border-radius: 50%;
            border: 2px solid #c8d3df; border-top-color: #1f77b4; animation: fbr-spin 1s steps(8) infinite; }
@keyframes fbr-spin { to { transform: rotate(360deg); } }
"""
