//! Reachability: the two arms' URDFs, IK and arm assignment.
