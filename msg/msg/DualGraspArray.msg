std_msgs/Header header            # stamp of the clouds planned on, frame_id = world frame
DualGrasp[] grasps                # best first
string planner                    # diffusion | analytic
float32 planning_time             # s, from clouds received to publish
uint32 candidates                 # pairs sampled before verification
