"""The minimum-time conversion (CasADi + IPOPT) on tiltcli's own model.

:mod:`tiltcli.optimal.model` writes the equations of motion of :mod:`tiltcli.physics`
(paper Eq. 1-4) as CasADi expressions, held equal to the reference ``derivatives`` by a
test; :mod:`tiltcli.optimal.problem` transcribes the conversion by direct collocation
(Radau) and solves it; :mod:`tiltcli.optimal.refly` flies the optimal inputs again in
tiltcli's own plant and checks every constraint on the flown run. CasADi is imported only
here (lazily by the callers above this layer).
"""
