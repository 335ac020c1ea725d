"""The inverse ``t(s)``: table lookup, ODE ``dt/ds = 1/‖P'‖``, and safeguarded Newton.

Every method attaches its gradients by the implicit-function theorem or the table's own
differentiable ``t(s)``, never by differentiating the search or the solver. The public
``torcharc.invert`` lives above the method configs, in ``torcharc.entry``.
"""
