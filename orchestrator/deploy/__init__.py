"""The loop as deployed: one system config split into two halves that talk over a network.

:mod:`.split` cuts a validated system at its channel into the operator half and the patient
half (``telecosim split``), each an ordinary config whose channel is one end of the NetworkLink
FMU; :mod:`.pair` runs both halves on one machine and joins their records by communication
point (``telecosim split-run``). docs/deploy.md is the user's guide.
"""
