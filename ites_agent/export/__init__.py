"""Task models in the formats robot-side executors load (`ites export FORMAT`).

`bt`: a BehaviorTree.CPP v4 XML tree with the node models Groot2 reads.
"""
