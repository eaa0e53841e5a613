"""What every child would otherwise build for itself, built once in the fork server the children come from.

Imported by the fork server only (:meth:`app.runtime.children.ChildPool.start`): a child loads the server's model
files again (the settings carry their keys), and the first one would build the unit registry (half a second).
"""

from fbr_core.model.units import registry

registry()
