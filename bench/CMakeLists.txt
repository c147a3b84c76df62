# Peer benchmarks live behind `parallax bench ...`; peers found here are optional.
