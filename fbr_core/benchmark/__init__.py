"""The control benchmark of the fixed bed (protocol ``fbr-bench-1``): protocol, scenarios, scores and runs."""
