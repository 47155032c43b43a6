"""flyinghand_sym: symbolic modelling and controller synthesis of a flying hand.

A quadrotor UAV carrying a 3-DoF delta parallel manipulator and an underactuated three-finger gripper
(Tummers, Fumagalli, Carloni, "Aerial Grasping: Modeling and Control of a Flying Hand").
"""

__version__ = "0.1.0"
__url__ = "https://github.com/flyinghand-sym/flyinghand_sym"
__maintainer__ = "flyinghand_sym developers <dev@flyinghand-sym.invalid>"
