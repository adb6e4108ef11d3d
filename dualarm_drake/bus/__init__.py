"""Message buses between processes: the LCM tcpq:// hub (hub.py), so that
two pydrake processes can exchange LCM messages through
``DrakeLcm("tcpq://127.0.0.1:PORT")`` with sub-millisecond latency.

Standard library only: nothing here imports Drake.
"""
