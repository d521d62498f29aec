"""
The ROS 2 node graph: thin adapters between messages and the core.

``simulator_node`` runs episodes on :class:`raed_ros.cell.Simulator`,
``distraction_node`` draws each episode's distraction with
:func:`raed_ros.cell.draw_distraction` and ``aurora_node`` drives
:class:`raed_ros.aurora.Aurora`. Message formats live in :mod:`convert`, QoS in
:mod:`qos`; ``raed cell`` (:mod:`cell`) starts the three as processes. The
contract is documented in the README, section "Interfaces".
"""
