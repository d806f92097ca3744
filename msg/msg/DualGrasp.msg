ArmGrasp[] arms                   # two entries, one per arm
float32 score                     # ranking score, higher is better
float32 energy                    # model energy, lower is better (NaN for the analytic planner)
float32 fc_probability            # force-closure head (NaN for the analytic planner)
float32 collision_probability     # collision head, the larger of the two grippers (NaN likewise)
float32 fc_margin                 # analytic wrench-test margin on the observed cloud
bool force_closure                # the analytic dual-arm test passed on the observed cloud
