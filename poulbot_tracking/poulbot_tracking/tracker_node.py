"""tracker: the chicks' tracks (VB-GMM detection seeded by particle-filter predictions, persistent
identities) from the detector's foreground, and the group's statistics.

Subscribes `vision/foreground` and `vision/robots`; publishes `tracking/chicks`, `tracking/group`, and an
experiment event for every manual correction, which the `tracking/correct` service (poulbot_msgs/CorrectTrack)
accepts: move a track, swap two identities, or delete a track, from a given time on.

A foreground message the tracker cannot use (points without weights, values that are not finite, a frame
older than the last one, or stamped more than `future_stamp_tolerance_s` ahead of this node's clock) is refused
before it changes any track, logged once per kind and counted in /diagnostics: one bad frame must not scatter
every track over an hour of predicted motion."""
from __future__ import annotations

from diagnostic_msgs.msg import KeyValue
from poulbot_msgs.msg import ExperimentEvent, Foreground, GroupState, RobotDetectionArray, TrackedChickArray
from poulbot_msgs.srv import CorrectTrack
from rclpy.node import Node
from std_msgs.msg import String

from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import event_qos, sensor_qos, state_qos
from poulbot.tooling.ros_params import ParameterError, ParamSpec, ParameterNode
from poulbot.tooling.stamps import stamp_to_s
from poulbot.tracking.group_stats import group_statistics
from poulbot.tracking.tracker import CONFIRMED, COASTING, LOST, Correction, TrackerInputError
from poulbot.tracking.tracker_configuration import (CONFIG_TOPIC, TrackerConfigurationError,
                                                    configuration_from_parameters)
from poulbot_tracking.conversions import (foreground_arrays, group_state_message, robot_positions,
                                          tracked_chicks_message)

PARAMETERS = [
    ParamSpec("animals", 0, "how many animals are in view: never more tracks, a lost one found again keeps its "
              "identity, a group that starts in one clump is split from the first frame; 0 = unknown",
              range=(0, 1000)),
    ParamSpec("animal_length_m", 0.0, "one animal's body length (calibration unit, px without one) if known: wins "
              "over the length learnt from the blobs; 0 = learn it", range=(0.0, 10000.0)),
    ParamSpec("animal_weight", 0.0, "one animal's foreground weight (pixels) if known: wins over the learnt one; "
              "0 = learn it", range=(0.0, 1e7)),
    ParamSpec("animal_memory_s", 30.0, "the animal model follows the blobs of the last this long (animals grow)",
              range=(0.1, 86400.0)),
    ParamSpec("prior_sigma_scale", 1.15, "the mixture prior's spread, in the animal's sigmas", range=(0.2, 5.0)),
    ParamSpec("prior_strength", 2.0, "the mixture prior's weight (nu0), in animals' foreground weights, times the "
              "animal's squared aspect (minor / major variance: a round prior binds a round animal)",
              range=(0.001, 100.0)),
    ParamSpec("prune_fraction", 0.005, "a component holding less than this fraction of an animal is dropped",
              range=(0.0, 1.0)),
    ParamSpec("merge_radius_lengths", 0.66, "components closer than this (body lengths) may be merged",
              range=(0.0, 10.0)),
    ParamSpec("particles", 200, "particles per animal", range=(10, 5000), read_only=True),
    ParamSpec("alpha_per_s", 0.05, "particle filter: velocity decay rate alpha (1 / the velocity's memory)",
              range=(0.0, 100.0)),
    ParamSpec("motion_scale", 2.5, "particle filter: its velocity diffusion, in the tracks' measured one (it must "
              "cover the turns an average hides); 0 = not learnt, filter_speed_lengths_per_s throughout",
              range=(0.0, 100.0)),
    ParamSpec("filter_speed_lengths_per_s", 2.2, "particle filter: stationary speed spread beta, in body lengths "
              "per second, until the motion is measured", range=(0.0, 1000.0)),
    ParamSpec("filter_gamma_per_length", 27.0, "particle filter: weight sharpness gamma per body length, "
              "w = exp(-gamma |x - x_hat|)", range=(0.1, 10000.0)),
    ParamSpec("filter_initial_sigma_lengths", 0.11, "a new filter's position spread, in body lengths",
              range=(0.0, 10.0)),
    ParamSpec("filter_initial_speed_lengths_per_s", 0.55, "a new filter's speed spread, in body lengths per second",
              range=(0.0, 100.0)),
    ParamSpec("confirm_frames", 3, "frames before a new track is confirmed", range=(1, 100)),
    ParamSpec("coast_timeout_s", 3.0, "an unseen animal away from the robots is lost after this", range=(0.1, 600.0)),
    ParamSpec("hidden_timeout_s", 30.0, "an unseen animal beside a robot (hidden by it) is kept this long",
              range=(0.1, 3600.0)),
    ParamSpec("birth_distance_lengths", 0.66, "foreground this far (body lengths) from every prediction starts a "
              "new track", range=(0.01, 100.0)),
    ParamSpec("birth_min_fraction", 0.3, "a new animal's component must hold this fraction of an animal's weight",
              range=(0.0, 10.0)),
    ParamSpec("split_margin", 0.6, "a component holding its tracks' weight and (1 + this) animals' more gets "
              "another seed", range=(0.1, 10.0)),
    ParamSpec("max_jump_lengths", 1.65, "a sighting farther than this (body lengths) from a prediction is not "
              "that animal", range=(0.01, 100.0)),
    ParamSpec("reacquire_distance_lengths", 2.2, "a new animal this close (body lengths) to an unseen track's last "
              "position is that track's animal", range=(0.0, 100.0)),
    ParamSpec("hidden_margin_lengths", 0.88, "a prediction this close (body lengths) to a robot's body or shadow "
              "may be hidden by it", range=(0.0, 100.0)),
    ParamSpec("impute_masked", True, "an animal partly under a robot's mask: add the masked part of its predicted "
              "body to the frame, so that its visible sliver stays its own and its centre is not pulled off the robot "
              "(needs calibration_file)"),
    ParamSpec("impute_fraction", 0.7, "the imputed part's weight, as a fraction of a whole animal's",
              range=(0.0, 1.0)),
    ParamSpec("min_real_fraction", 0.1, "a component holding less real foreground than this fraction of an animal "
              "is not a sighting", range=(0.0, 1.0)),
    ParamSpec("impute_rounds", 3, "rounds of imputation: the first centred on the predictions, each further one "
              "on the components just fitted (where an animal's sliver and its hidden part agree)", range=(1, 10)),
    ParamSpec("hidden_follow_robot", True, "an animal unseen beside a robot moves with the robot (imprinted chicks "
              "pressed against it follow it in its shadow)"),
    ParamSpec("hidden_follow_fraction", 0.8, "the fraction of the robot's velocity an animal unseen beside it keeps "
              "(chicks trail a moving robot; the robot's body pushes them round its bumper as it draws ahead)",
              range=(0.0, 1.5)),
    ParamSpec("hidden_speed_lengths_per_s", 0.11, "the own speed spread (body lengths per second) of an animal "
              "that moves with a robot", range=(0.0, 100.0)),
    ParamSpec("hidden_relative_window_s", 1.0, "a seen animal's motion relative to its robot is measured over this "
              "last time", range=(0.1, 10.0)),
    ParamSpec("hidden_relative_time_s", 0.0, "an animal unseen beside a robot keeps its motion relative to the "
              "robot, fading with this time constant; 0 = moves with the robot alone", range=(0.0, 60.0)),
    ParamSpec("robot_velocity_time_s", 0.3, "the robots' velocities are smoothed over this time",
              range=(0.01, 10.0)),
    ParamSpec("hidden_spacing_lengths", 0.66, "an unseen animal beside a robot keeps this far (body lengths) from "
              "every other track (two animals cannot overlap); 0 = not applied", range=(0.0, 10.0)),
    ParamSpec("resolve_crossings", False, "after two tracks touch and part, give identities back by their motion "
              "before the contact (for animals that glide past each other)"),
    ParamSpec("contact_distance_lengths", 0.44, "two tracks this close (body lengths) are in contact",
              range=(0.0, 10.0)),
    ParamSpec("separate_distance_lengths", 0.66, "two tracks in contact are apart again beyond this (body lengths)",
              range=(0.0, 10.0)),
    ParamSpec("crossing_margin", 0.5, "the crossed assignment must fit the motion before a contact this much better "
              "(a fraction of the kept one's error)", range=(0.0, 1.0)),
    ParamSpec("max_contact_s", 1.0, "a contact longer than this is forgotten (the velocities before it no longer "
              "tell)", range=(0.0, 60.0)),
    ParamSpec("confidence_time_s", 2.0, "a coasting track's confidence decays with this time constant",
              range=(0.01, 600.0)),
    ParamSpec("animal_height_m", 0.04, "the height of the animals' backs over the floor (with calibration_file: "
              "the plane the detector maps them onto, its chick_height_m)", range=(0.0, 1.0)),
    ParamSpec("calibration_file", "", "camera calibration (camera_info YAML with arena_to_camera): where the "
              "camera is, so that an animal a robot hides is looked for in the robot's shadow; empty = not used",
              read_only=True),
    ParamSpec("seed", 0, "seed of the particle filters", range=(0, 2**31 - 1), read_only=True),
    ParamSpec("future_stamp_tolerance_s", 1.0, "a foreground frame stamped further than this ahead of this node's "
              "clock is refused (a wrong clock; DDS latency and the clock skew of two machines stay far below)",
              range=(0.0, 3600.0)),
]


# The parameters that are TrackerConfig fields of the same name (set at start, and again when retuned); the
# animal model's given sizes and memory are read at start only (the model is built then).
NOT_CONFIG = ("particles", "alpha_per_s", "calibration_file", "seed", "future_stamp_tolerance_s")
CONFIG_PARAMETERS = tuple(spec.name for spec in PARAMETERS if spec.name not in NOT_CONFIG)


def check_rules(values) -> str | None:
    if values["separate_distance_lengths"] <= values["contact_distance_lengths"]:
        return (f"separate_distance_lengths ({values['separate_distance_lengths']}) must exceed "
                f"contact_distance_lengths ({values['contact_distance_lengths']}): tracks part only beyond their "
                f"contact")
    return None


class TrackerNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("tracker", PARAMETERS, validate=check_rules, **node_kwargs)
        p = self.params.values
        try:  # the whole configuration (calibration included), published for the recording: re-tracking uses it
            self.configuration = configuration_from_parameters(dict(p))
        except TrackerConfigurationError as error:
            raise ParameterError(str(error)) from None
        self.tracker = self.configuration.build_tracker()
        self.config_pub = self.create_publisher(String, CONFIG_TOPIC, event_qos(depth=10))
        self.config_pub.publish(String(data=self.configuration.to_yaml()))
        self.add_post_set_parameters_callback(self._retune)
        self.last_robots: RobotDetectionArray | None = None
        self.chicks_pub = self.create_publisher(TrackedChickArray, "tracking/chicks", state_qos())
        self.group_pub = self.create_publisher(GroupState, "tracking/group", state_qos())
        self.event_pub = self.create_publisher(ExperimentEvent, "experiment/events", event_qos())
        self.create_subscription(RobotDetectionArray, "vision/robots", self._on_robots, sensor_qos())
        self.create_subscription(Foreground, "vision/foreground", self._on_foreground, sensor_qos(depth=10))
        self.create_service(CorrectTrack, "tracking/correct", self._on_correct)

    def _retune(self, _parameters) -> None:
        p, tracker = self.params.values, self.tracker
        for name in CONFIG_PARAMETERS:
            setattr(tracker.config, name, p[name])
        tracker.filters.alpha_per_s = p["alpha_per_s"]
        tracker.retune()
        self.configuration.parameters = dict(p)
        self.config_pub.publish(String(data=self.configuration.to_yaml()))

    def _on_robots(self, message: RobotDetectionArray) -> None:
        self.last_robots = message

    def _on_foreground(self, message: Foreground) -> None:
        health = health_of(self)
        time_s = stamp_to_s(message.header.stamp)
        now_s = self.get_clock().now().nanoseconds * 1e-9
        ahead_s = time_s - now_s
        if now_s > 0 and ahead_s > self.params.values["future_stamp_tolerance_s"]:
            return health.refuse("foreground stamped in the future",
                                 f"frame {message.frame_number} stamped {ahead_s:.3f} s ahead of this node's clock "
                                 f"(future_stamp_tolerance_s {self.params.values['future_stamp_tolerance_s']:g}): "
                                 f"check the camera PC's clock (NTP) or use_sim_time on both")
        try:
            points, weights, blobs = foreground_arrays(message)
        except ValueError as error:  # x_m and y_m of different lengths
            return health.refuse("malformed foreground", f"frame {message.frame_number}: {error}")
        robot_ids, robots = robot_positions(self.last_robots)
        try:
            tracks = self.tracker.update(time_s, points, weights, blobs, robots)
        except TrackerInputError as error:
            return health.refuse("unusable foreground", f"frame {message.frame_number}: {error}")
        self.chicks_pub.publish(tracked_chicks_message([t for t in tracks if t.status != LOST], message.header,
                                                       message.frame_number, message.feature_height_m))
        counted = [t.position for t in tracks if t.status in (CONFIRMED, COASTING)]
        self.group_pub.publish(group_state_message(group_statistics(counted, robots), robot_ids, message.header))

    def _on_correct(self, request, response):
        action = {CorrectTrack.Request.ACTION_MOVE: "move", CorrectTrack.Request.ACTION_SWAP: "swap",
                  CorrectTrack.Request.ACTION_DELETE: "delete"}.get(request.action)
        if action is None:
            response.success, response.message = False, f"unknown action {request.action}: 0 move, 1 swap, 2 delete"
            return response
        from_s = stamp_to_s(request.from_time)
        if from_s == 0.0:
            from_s = self.tracker.time_s if self.tracker.time_s is not None else 0.0
        correction = Correction(action, from_s, int(request.track_id), int(request.other_track_id),
                                (request.position.x, request.position.y))
        try:
            self.tracker.correct(correction)
        except (KeyError, ValueError) as error:
            response.success, response.message = False, str(error)
            return response
        event = ExperimentEvent(type=ExperimentEvent.TYPE_TRACK_CORRECTION, source=self.get_fully_qualified_name(),
                                description=f"track correction: {action} {request.track_id}"
                                            + (f" <-> {request.other_track_id}" if action == "swap" else ""),
                                data=[KeyValue(key="action", value=action), KeyValue(key="from_s", value=f"{from_s:.9f}"),
                                      KeyValue(key="track_id", value=str(request.track_id)),
                                      KeyValue(key="other_track_id", value=str(request.other_track_id)),
                                      KeyValue(key="x_m", value=repr(request.position.x)),
                                      KeyValue(key="y_m", value=repr(request.position.y))])
        if self.tracker.time_s is not None and from_s <= self.tracker.time_s:  # applied now, before the next frame
            event.data.append(KeyValue(key="applied_after_s", value=f"{self.tracker.time_s:.9f}"))
        event.header.stamp = self.get_clock().now().to_msg()
        self.event_pub.publish(event)
        response.success, response.message = True, event.description
        return response


main = main_for(TrackerNode)
